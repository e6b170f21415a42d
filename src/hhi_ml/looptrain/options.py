"""The ``loop:`` keys of ``hhi-ml loop-train``, checked once before anything is trained."""

from __future__ import annotations

import math
from dataclasses import dataclass

from hhi_ml.errors import HhiError
from hhi_ml.looptrain.rollout import Mixing

@dataclass(frozen=True)
class LoopOptions:
    """The ``loop:`` section; its defaults live in conf/loop_train.yaml alone (one place for each)."""

    rounds: int
    beta: float
    beta_decay: float
    noise_v: float
    noise_omega: float
    noise_tau_s: float
    noise_decay: float
    takeover_m: float
    release_m: float
    rollouts_per_trial: int
    sample_stride: int
    val_share: float
    warm_start: bool
    keep_recorded: bool
    seed: int

    def mixing(self, round_: int) -> Mixing:
        """Round ``round_`` (1, 2, …): β = beta · beta_decay^(round − 1), the noise likewise."""
        decay = self.beta_decay ** (round_ - 1)
        noise = self.noise_decay ** (round_ - 1)
        return Mixing(beta=self.beta * decay, noise_v=self.noise_v * noise, noise_omega=self.noise_omega * noise,
                      noise_tau_s=self.noise_tau_s, takeover_m=self.takeover_m, release_m=self.release_m)

    def leader_seed(self, round_: int, rollout: int) -> int:
        """Fresh drift and gait phases for every round and rollout (never the playback's seed)."""
        return self.seed + round_ * max(1, self.rollouts_per_trial) + rollout


KEYS = tuple(LoopOptions.__dataclass_fields__)


def loop_options(section: dict) -> LoopOptions:
    """LoopOptions from the ``loop`` config section; a bad key or value is one line naming it."""
    section = dict(section)
    unknown = [k for k in section if k not in KEYS]
    if unknown:
        raise HhiError(f"loop.{unknown[0]}: unknown key (expected one of {', '.join(KEYS)})")
    missing = [k for k in KEYS if k not in section]
    if missing:
        raise HhiError(f"loop.{missing[0]}: missing (conf/loop_train.yaml gives every loop key a value)")
    try:
        opts = LoopOptions(**{k: _cast(k, v) for k, v in section.items()})
    except (TypeError, ValueError) as exc:
        raise HhiError(f"loop: {exc}") from None
    checks = [
        ("rounds", opts.rounds >= 0, "a whole number ≥ 0"),
        ("beta", 0.0 <= opts.beta <= 1.0, "a share between 0 and 1"),
        ("beta_decay", 0.0 <= opts.beta_decay <= 1.0, "a factor between 0 and 1"),
        ("noise_v", opts.noise_v >= 0, "a speed ≥ 0 m/s"),
        ("noise_omega", opts.noise_omega >= 0, "a turn rate ≥ 0 rad/s"),
        ("noise_tau_s", opts.noise_tau_s > 0, "a time > 0 s"),
        ("noise_decay", 0.0 <= opts.noise_decay <= 1.0, "a factor between 0 and 1"),
        ("takeover_m", opts.takeover_m > 0, "a stretch > 0 m"),
        ("release_m", 0 <= opts.release_m < opts.takeover_m, f"a stretch ≥ 0 m below takeover_m={opts.takeover_m:g}"),
        ("rollouts_per_trial", opts.rollouts_per_trial >= 1, "a whole number ≥ 1"),
        ("sample_stride", opts.sample_stride >= 1, "a whole number ≥ 1"),
        ("val_share", 0.0 <= opts.val_share < 1.0, "a share in [0, 1)"),
    ]
    for key, ok, expected in checks:
        if not ok:
            raise HhiError(f"loop.{key}={getattr(opts, key)!r}: expected {expected}")
    return opts


_TYPES = {"int": int, "float": float, "bool": bool}  # the annotations, as strings (postponed evaluation)


def _cast(key: str, value):
    kind = _TYPES[LoopOptions.__dataclass_fields__[key].type]
    try:
        return _typed(kind, key, value)
    except (TypeError, ValueError) as exc:
        if str(exc).startswith("loop."):
            raise
        raise ValueError(f"loop.{key}={value!r}: expected {'true or false' if kind is bool else 'a number'}") from None


def _typed(kind: type, key: str, value):
    if kind is bool:
        if not isinstance(value, bool):
            raise ValueError(f"loop.{key}={value!r}: expected true or false")
        return value
    if kind is int:
        if isinstance(value, bool) or not float(value).is_integer():
            raise ValueError(f"loop.{key}={value!r}: expected a whole number")
        return int(value)
    number = float(value)
    if not math.isfinite(number) and key != "takeover_m":
        raise ValueError(f"loop.{key}={value!r}: expected a finite number")
    return number
