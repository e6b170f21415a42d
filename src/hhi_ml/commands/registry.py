"""``hhi-ml registry list|promote|rollback``: production decoders per participant, moved by hand."""

from __future__ import annotations

import json

from omegaconf import DictConfig

from hhi_ml.errors import HhiError
from hhi_ml.tracking import registry

ACTIONS = ("list", "promote", "rollback")


def listing(cl) -> list[dict]:
    """One row per registered decoder: its production version described, or why there is none."""
    rows = []
    for name in registry.decoder_models(cl):
        mv = registry.production(cl, name)
        if mv is None:
            rows.append({"participant": registry.participant_of(name), "name": name, "version": None,
                         "versions": len(registry.versions(cl, name))})
        else:
            rows.append(registry.describe(cl, mv))
    return rows


def table(rows: list[dict]) -> str:
    head = ["participant", "version", "model", "held-out R²", "delay", "data hash", "age", "by", "why"]
    body = []
    for r in rows:
        if r["version"] is None:
            body.append([r["participant"], "–", f"no production version ({r['versions']} registered)", "", "", "", "", "", ""])
            continue
        r2 = " ".join(f"{k.removeprefix('test_r2_')} {v:.3f}" for k, v in r["metrics"].items()) or "–"
        delay = r["delay_ms"] if r["delay_ms"] == "?" else f"{r['delay_ms']} ms"
        why = r["why"] if len(r["why"]) <= 60 else r["why"][:57] + "…"
        body.append([r["participant"], str(r["version"]), r["model"], r2, delay, str(r["data_hash"]), r["age"], r["by"], why])
    widths = [max(len(str(row[i])) for row in [head, *body]) for i in range(len(head))]
    return "\n".join("  ".join(str(c).ljust(w) for c, w in zip(row, widths)).rstrip() for row in [head, *body])


def _seconds(value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0:
        raise HhiError(f"lock_timeout_s={value!r}: expected a number of seconds ≥ 0")
    return float(value)


def run(cfg: DictConfig):
    action = str(cfg.action)
    if action not in ACTIONS:
        raise HhiError(f"action={action!r}: expected one of {', '.join(ACTIONS)} (hhi-ml registry list|promote|rollback)")
    cl = registry.client(str(cfg.tracking.uri))
    if action == "list":
        rows = listing(cl)
        if bool(cfg.json):
            print(json.dumps(rows, default=str))
        elif not rows:
            print(f"no registered decoders (decoder-<participant>) in {cfg.tracking.uri}")
        else:
            print(table(rows))
        return rows
    if cfg.participant is None:
        raise HhiError(f"participant: required for {action} (e.g. hhi-ml registry {action} participant=P03)")
    participant = str(cfg.participant)
    version = None if cfg.version is None else str(cfg.version)
    why = str(cfg.reason) if cfg.reason else f"{action} by hand"
    move = registry.promote if action == "promote" else registry.rollback
    version, previous = move(cl, participant, version, by=registry.user(), why=why, lock_dir=str(cfg.lock_dir),
                             timeout_s=_seconds(cfg.lock_timeout_s))
    print(f"{registry.model_name(participant)}@{registry.PRODUCTION}: v{previous or '–'} → v{version} "
          f"({action} by {registry.user()}: {why})")
    return version
