"""The import report: every lag, angle, boundary, gap and drop, as JSON and as readable Markdown."""

from __future__ import annotations

REPORT_JSON = "import_report.json"
REPORT_MD = "import_report.md"


def _fmt(value, digits: int = 3) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def clock_gaps(gaps: dict) -> str:
    """'2 gaps in the stamps (83 samples missing, longest 80): 80 at 12.3 s (line 12345), …'."""
    where = ", ".join(f"{g['samples']} at {g['at_s']:g} s" + (f" (line {g['line']})" if "line" in g else "")
                      for g in gaps["at"])
    more = ", …" if gaps["count"] > len(gaps["at"]) else ""
    return (f"{gaps['count']} gap{'s' * (gaps['count'] != 1)} in the stamps ({gaps['missing_samples']} samples "
            f"missing, longest {gaps['longest_samples']}): {where}{more}")


def _trial_clock_gaps(t: dict) -> str | None:
    gaps = t.get("clock", {}).get("gaps")  # a trial with its own clock (the thesis files)
    return clock_gaps(gaps) if gaps else None


def _long_gaps(t: dict) -> str | None:
    """The long gaps of a trial and what was done: it was split there, or voided for them."""
    if not t.get("long_gaps"):
        return None
    listed = ", ".join(f"{g['samples']} samples at {g['at_s']:g} s" for g in t["long_gaps"])
    if t.get("part"):
        return f"part {t['part']} of the trial split at gaps longer than gaps.max_gap_s ({listed})"
    return f"gaps longer than gaps.max_gap_s: {listed}"


def _block_lines(blk: dict) -> list[str]:
    lines = [f"### Block {blk['block']} — {blk['status']}", "", f"Files: {', '.join(blk['source']) or '–'}  "]
    if blk.get("cause"):
        lines.append(f"**Void:** {blk['cause']}  ")
    clock = blk.get("clock")
    if clock:
        for name, c in clock.items():
            lines.append(f"{name} clock: {c['rate_hz']:.6g} Hz, {c['samples']} samples, host jitter "
                         f"{c['jitter_rms_ms']:.3g} ms rms (max {c['jitter_max_ms']:.3g} ms)"
                         + (f", stamps on a {c['tick_ms']:.4g} ms tick" if c.get("tick_ms") else "")
                         + (f"; {clock_gaps(c['gaps'])}" if c.get("gaps") else "") + "  ")
    for name, text in blk.get("resampled", {}).items():
        lines.append(f"{name}: {text}  ")
    bias = blk.get("bias")
    if bias:
        value = ", ".join(_fmt(v, 4) for v in bias["value"])
        spans = ", ".join(f"{a:g}–{b:g} s" for a, b in bias.get("segments_s", [])) or "none"
        lines.append(f"bias ({bias['method']}): [{value}] from {spans}" + (f" — {bias['note']}" if bias.get("note") else "") + "  ")
    align = blk.get("alignment")
    if align:
        text = f"lag ({align['method']}): {align['lag_s']:+.3f} s (force after motion)"
        if "peak" in align:
            text += f", correlation peak {align['peak']:.3f}, runner-up {_fmt(align.get('runner_up'))}; {align.get('compared')}"
        lines.append(text + "  ")
    if "heading_offset_deg" in blk:
        lines.append(f"heading offset: {blk['heading_offset_deg']:+.2f}°  ")
    if blk.get("trial_cut"):
        lines.append(f"trials cut: {blk['trial_cut']}  ")
    for note in blk.get("notes", []):
        lines.append(f"note: {note}  ")
    if blk["trials"]:
        lines += ["", "| trial | status | start s | stop s | samples | angle ° | reach m | gaps filled | remarks |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for t in blk["trials"]:
            gaps = ", ".join(f"{g['samples']}@{g['at_s']:g}s" for g in t.get("gaps_filled", [])) or "–"
            remarks = "; ".join(filter(None, [t.get("cause"), *t.get("flags", []), t.get("heading"),
                                              _trial_clock_gaps(t),
                                              _long_gaps(t),
                                              f"split from trial {t['split_from']}" if "split_from" in t else None,
                                              f"trimmed {t['trimmed_rows'][0]}+{t['trimmed_rows'][1]} rows"
                                              if t.get("trimmed_rows") else None])) or "–"
            lines.append(f"| {t['trial']} | {t['status']} | {_fmt(t.get('start_s'))} | {_fmt(t.get('stop_s'))} | "
                         f"{_fmt(t.get('samples'))} | {_fmt(t.get('angle_deg'), 2)} | {_fmt(t.get('reach_m'), 2)} | "
                         f"{gaps} | {remarks} |")
    if blk.get("dropped"):
        lines += ["", "Dropped: " + "; ".join(f"{d['what']} {d['start_s']:g}–{d['stop_s']:g} s ({d['why']})"
                                              for d in blk["dropped"])]
    return lines + [""]


def render_markdown(report: dict, manifest) -> str:
    count = len(manifest.participants)
    lines = ["# Import report", "",
             f"Dataset: {count} participant{'s' * (count != 1)} at {manifest.sample_rate_hz:g} Hz, "
             f"{'labelled' if manifest.labelled else 'not labelled (run `hhi-ml label`)'}.", ""]
    last = report.get("last_import", {})
    if last:
        lines += [f"Last import: format `{last.get('format')}`, participants {', '.join(last.get('participants', []))}.", ""]
    for pid, entry in report["participants"].items():
        meta = manifest.participants.get(pid, {})
        kept = meta.get("import", {})
        lines += [f"## {pid}", "",
                  f"Format `{entry.get('format')}`; {meta.get('trials', 0)} trials written "
                  f"({kept.get('flagged_trials', 0)} flagged), {kept.get('void_trials', 0)} void trials, "
                  f"{kept.get('void_blocks', 0)} void blocks; channels missing: "
                  f"{', '.join(meta.get('channels_missing', [])) or 'none'}.", ""]
        if entry.get("dropped"):
            lines += [f"**Not written:** {entry['dropped']}", ""]
        for note in entry.get("notes", []):
            lines.append(f"note: {note}  ")
        files = entry.get("provenance", {}).get("files", {})
        if files:
            lines += ["Files: " + ", ".join(f"`{name}` ({digest[7:19]})" for name, digest in files.items()), ""]
        for blk in entry["blocks"]:
            lines += _block_lines(blk)
    return "\n".join(lines) + "\n"
