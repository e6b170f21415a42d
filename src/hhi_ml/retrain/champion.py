"""Champion and challenger on the same held-out trials: the floor and the rule that move ``production``.

The challenger (the decoder just trained) and the champion (the version holding ``production``)
are both scored by :func:`hhi_ml.training.score` on the *challenger's* test split: the same
dataset, participant and split config (kind, fractions, seed), hence the same held-out trials
(a split is a function of the trial list and its config). Each decoder reads those trials with
its own inputs, delay and history. The score is the mean held-out R² over the challenger's
outputs; the challenger is promoted iff

    challenger ≥ champion − tolerance          (tolerance: retrain.tolerance, default 0)

so a tie promotes the newer decoder (trained on the newer data) and NaN never wins. A champion
that cannot be scored on these trials (it reads columns the data no longer have, another sample
rate) is kept, with the reason written down: moving the alias then is a person's call
(``hhi-ml registry promote``).

The floor, before any champion (and so also for a first decoder, which has none): on the same
test trials, *every* output's held-out R² must be above that of the ``mean`` decoder fitted on
the challenger's own training windows (same samples, so the same R² denominator: beating its R²
is beating its MSE) and at least ``retrain.min_r2``. Each output drives the robot, so a decoder
useless on ω is not rescued by a good v. Below the floor the version is registered and kept,
never promoted by a retrain; a person may still promote it.

Limit: when a participant's data grew, the champion may have trained on trials that are now in
the challenger's test set; that favours the champion (the comparison errs towards keeping).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

from hhi_ml.errors import HhiError

RULE = "promote iff mean held-out R² (challenger) >= mean held-out R² (champion) - {tolerance:g}, both on the challenger's test trials"
FLOOR = "every output's held-out R² > the training mean's and >= retrain.min_r2={min_r2:g}, on the same test trials"


@dataclass
class Verdict:
    promote: bool
    reason: str
    challenger: float
    champion: float | None = None
    champion_version: str | None = None
    tags: dict = field(default_factory=dict)   # written on the challenger's version
    baseline: dict = field(default_factory=dict)  # the mean decoder's held-out R² per output


def heldout(decoder, dataset_dir: str, participant: str, split: dict, outputs) -> tuple[float, dict, int]:
    """(mean R² over ``outputs``, all metrics, samples) of ``decoder`` on ``split``'s test trials."""
    from hhi_ml.training import score

    probe = copy.copy(decoder)  # the split to score on is read from provenance; keep the original's
    probe.provenance = {**decoder.provenance, "participant": participant, "split": dict(split)}
    metrics, n, _ = score(probe, str(dataset_dir), participant, "test")
    missing = [o for o in outputs if f"test_r2_{o}" not in metrics]
    if missing:
        raise HhiError(f"the decoder predicts {', '.join(decoder.outputs)}, not {', '.join(missing)}")
    return float(sum(metrics[f"test_r2_{o}"] for o in outputs) / len(outputs)), metrics, n


def mean_baseline(challenger, train):
    """The ``mean`` decoder fitted on ``train`` (the challenger's training windows), reading the
    challenger's inputs, delay and history, so it is scored on exactly the challenger's test samples."""
    from hhi_ml.models.decoders import build_decoder

    base = build_decoder({"name": "mean", "kind": "mean"}, challenger.inputs, challenger.outputs, challenger.delay_ms,
                         challenger.history_ms, challenger.sample_rate_hz, scale_inputs=challenger.scale_inputs)
    base.fit(train)
    base.provenance = dict(challenger.provenance)  # participant, window, split: where heldout() reads
    return base


def below_floor(ours: dict, base: dict, outputs, min_r2: float) -> str | None:
    """Why the challenger's held-out metrics ``ours`` are below the floor (``base``: the mean's), or None."""
    short = []
    for o in outputs:
        r2, floor = ours[f"test_r2_{o}"], base[f"test_r2_{o}"]
        if not math.isfinite(r2):
            short.append(f"{o} R² is not a number")
        elif not r2 > floor:
            short.append(f"{o} R² {r2:.4f} ≤ the training mean's {floor:.4f}")
        elif r2 < min_r2:
            short.append(f"{o} R² {r2:.4f} < retrain.min_r2={min_r2:g}")
    return "; ".join(short) or None


def _better(challenger: float, champion: float, tolerance: float) -> bool:
    return math.isfinite(challenger) and (not math.isfinite(champion) or challenger >= champion - tolerance)


def judge(challenger_decoder, dataset_dir: str, participant: str, split: dict, champion_decoder=None,
          champion_version: str | None = None, tolerance: float = 0.0, champion_error: str | None = None, *,
          baseline_decoder, min_r2: float) -> Verdict:
    """Score challenger, mean baseline and champion on the challenger's held-out trials; apply the floor, then the rule."""
    outputs = list(challenger_decoder.outputs)
    ours, metrics, n_ours = heldout(challenger_decoder, dataset_dir, participant, split, outputs)
    _, base, _ = heldout(baseline_decoder, dataset_dir, participant, split, outputs)
    baseline = {o: base[f"test_r2_{o}"] for o in outputs}
    rule = RULE.format(tolerance=tolerance)
    tags = {"promotion_rule": rule, "promotion_floor": FLOOR.format(min_r2=min_r2), "challenger_score": ours,
            "heldout_samples": n_ours, "heldout_split": dict(split), "score_outputs": ",".join(outputs),
            **{f"baseline_r2_{o}": r2 for o, r2 in baseline.items()}}
    short = below_floor(metrics, base, outputs, min_r2)
    floor = (f"below the floor on the same {n_ours}-sample test trials ({short}); not promoted — promote it by "
             f"hand if wanted") if short else None
    verdict = _against_champion(ours, n_ours, (dataset_dir, participant, split, outputs), tags, champion_decoder,
                                champion_version, tolerance, champion_error)
    verdict.baseline = baseline
    if floor:
        verdict.promote, verdict.reason = False, floor
    elif verdict.promote and verdict.champion is None:  # a first decoder: say what it cleared
        cleared = ", ".join(f"{o} {metrics[f'test_r2_{o}']:.4f} > mean {baseline[o]:.4f}" for o in outputs)
        verdict.reason += f"; above the floor (held-out R² {cleared}; retrain.min_r2={min_r2:g})"
    return verdict


def _against_champion(ours, n_ours, trials, tags, champion_decoder, champion_version, tolerance,
                      champion_error) -> Verdict:
    """The rule (module docstring) against the champion scored on ``trials`` (dataset, participant, split, outputs)."""
    if champion_decoder is None and champion_error is None:
        return Verdict(math.isfinite(ours), "no production version yet" if math.isfinite(ours) else
                       "challenger's held-out R² is not a number", ours, tags={**tags, "champion_score": "none"})
    theirs = None
    if champion_decoder is not None:
        try:
            theirs, _, n_theirs = heldout(champion_decoder, *trials)
            tags.update(champion_heldout_samples=n_theirs)
        except HhiError as exc:
            champion_error = str(exc)
    tags.update(champion_version=champion_version or "none")
    if theirs is None:
        tags.update(champion_score="unscored", champion_error=champion_error)
        return Verdict(False, f"champion v{champion_version} could not be scored on these trials ({champion_error}); "
                       f"production left as it was", ours, None, champion_version, tags)
    tags.update(champion_score=theirs)
    promote = _better(ours, theirs, tolerance)
    sign = "≥" if promote else "<"
    reason = (f"held-out R² {ours:.4f} {sign} champion v{champion_version} {theirs:.4f}"
              + (f" − {tolerance:g}" if tolerance else "") + f" on the same {n_ours}-sample test trials")
    return Verdict(promote, reason, ours, theirs, champion_version, tags)
