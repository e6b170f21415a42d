"""``make bench ARGS=study``.

The default study (mlp, all questions) batched beside unbatched (``study.batched=false``), each on fresh
stores in this run: the quick profile (``make run``'s; target ≤ 90 s) and the full one (648 decoders; target
≤ 5 min), every decoder's test R² matched by job key (target: within ±0.02), and the bookkeeping per
decoder. ``HHI_ML_BENCH_STUDY=quick`` (or ``full``) runs one profile; ``HHI_ML_BENCH_UNBATCHED=0`` skips
the unbatched runs (the slow half)."""

from __future__ import annotations

from hhi_ml.bench.common import default_dataset


def run() -> None:
    import os

    from hhi_ml.bench import batching
    from hhi_ml.cli import startup

    startup()  # the study verb's quiet MLflow and Lightning
    dataset = default_dataset()
    profiles = [p for p in os.environ.get("HHI_ML_BENCH_STUDY", "quick,full").split(",") if p]
    unbatched = os.environ.get("HHI_ML_BENCH_UNBATCHED", "1") != "0"
    targets = {"quick": 90, "full": 300}
    book = batching.bookkeeping(dataset)
    print(f"bookkeeping per decoder (CPU s, a batch of 12 Q2 jobs, {batching.load_note()}): training "
          f"{book['fit']:.2f} s; results and MLflow writes {book['no_figures'] - book['untracked']:.2f} s, with the "
          f"grid's two figures {book['figures'] - book['untracked']:.2f} s")
    for profile in profiles:
        b = batching.study_run(dataset, profile, True)
        line = (f"study ({profile} profile, mlp, {len(b['results']['_meta']['participants'])} participants), "
                f"{batching.load_note()}: batched {b['seconds']:.0f} s = {b['seconds'] / 60:.1f} min (CPU {b['cpu']:.0f} s), "
                f"{b['trained']} decoders trained (target ≤ {targets.get(profile, 0)} s)")
        if unbatched:
            u = batching.study_run(dataset, profile, False)
            same = batching.compare(batching.child_scores(b["uri"], b["study"]), batching.child_scores(u["uri"], u["study"]))
            print(f"{line} vs unbatched {u['seconds']:.0f} s = {u['seconds'] / 60:.1f} min (CPU {u['cpu']:.0f} s, "
                  f"{u['trained']} decoders): ×{u['seconds'] / b['seconds']:.1f} faster, ×{u['cpu'] / b['cpu']:.1f} less CPU")
            print(f"  same answers: {same['matched']} decoders matched by question and run name, test R² |Δ| at most "
                  f"{same['worst']['v']:.4f} (v), {same['worst']['omega']:.4f} (ω); {same['within']}/{same['matched']} "
                  f"within ±0.02 (target: all)")
        else:
            print(line)
        q2 = b["results"].get("q2", {})
        for p in b["results"]["_meta"]["participants"]:
            if p in q2:
                lo, hi = q2[p]["interval"]
                other = u["results"]["q2"][p]["best_delay_ms"] if unbatched and p in u["results"].get("q2", {}) else None
                print(f"  Q2 {p}: best shift of v {q2[p]['best_delay_ms']:.0f} ms [{lo:.0f}, {hi:.0f}] "
                      f"(n = {q2[p]['n_units']} held-out trials × {q2[p]['repetitions']} repetitions, "
                      f"{q2['headline_grid']} grid; unbatched {other if other is None else f'{other:.0f} ms'}); "
                      f"true delay {q2[p]['true_delay_ms']}")
        print(f"  report {b['dir'] / 'out' / 'report.md'}")
