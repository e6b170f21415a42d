"""The safety envelope: the last word on every command, after the decoder and the shaper.

Explicit limits, timeouts and states, as ros2_control's controllers have them:

- **Limits** per axis (linear v, angular ω), as ``diff_drive_controller``'s speed limiters:
  ``min_velocity ≤ x ≤ max_velocity``, ``|ẋ| ≤ max_acceleration`` (``max_deceleration`` while
  stopping), ``|ẍ| ≤ max_jerk``. Like the command shaper's axes, each approaches its target no
  faster than it can brake onto it; here the bound is exact for whole command periods
  (:func:`braking_bound`), so a velocity limit is never passed and a stop ends at exactly zero
  without reversing.
- **States** (``run``, ``limited``, ``stopping``, ``stopped``)::

      stopped ──(healthy ≥ healthy_s, decoder ready, no stop latched)──► run ◄──► limited
         ▲                                                              │  (out of distribution /
         └──────(both axes at rest)── stopping ◄──(fault, timeout, stop)┘   clear for clear_s)

  ``run`` follows the target within the limits; ``limited`` caps the velocities at
  ``limited_fraction`` of them; ``stopping`` decelerates to zero at ``max_deceleration``;
  ``stopped`` holds zero. The session starts ``stopped``.
- **Watchdog**: no sample for ``timeout_s``, a fault (NaN, out of the sensor's range, a fault
  status, a decoder that returns NaN once ready) → ``stopping``; back to ``run`` only after
  samples have been healthy for ``healthy_s`` without a break.
  A sample's age is judged by when it reached the kernel (its receive stamp), not by when the
  loop got round to it: after a stall of the loop the backlog it reads is old, and a sample
  older than ``timeout_s`` is never commanded (:meth:`Envelope.check_age`, a timeout fault).
  No command for longer than ``timeout_s`` while moving (the loop itself stalled: the robot
  went on with its last command unsupervised) is a timeout too.
- **Guard stop**: out-of-distribution input only slows the robot (``limited``) — for
  ``stop_after_s``; if it goes on that long without a break of ``clear_s``, the envelope stops
  and latches, as a stop on the control port does. It does not start again by itself: whatever
  made the inputs unlike the decoder's training (another participant, a loose handle, a sensor
  offset) needs a person to look, and ``{"cmd": "resume"}`` to release it.
- **Stop / resume**: a stop (the control port) latches until resumed.
- **Halt**: when the loop ends abnormally (an exception, a second Ctrl-C) there is no time to
  brake within the limits: :meth:`Envelope.halt` sets both axes to zero, ``stopped``, latched.

Every transition and fault is an event (time, kind, detail) for the session log.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields

from hhi_ml.errors import HhiError

RUN, LIMITED, STOPPING, STOPPED = "run", "limited", "stopping", "stopped"
STATES = (RUN, LIMITED, STOPPING, STOPPED)
EVENTS_KEPT = 10_000  # undrained events kept (the loop drains them after every command)


def braking_bound(error: float, step: float, dt: float) -> float:
    """The largest acceleration towards a target ``error`` away from which braking in whole steps
    (the acceleration falling by ``step`` = jerk·dt per command) still ends exactly on it.

    With a = (n + f)·step, the velocity covered until a reaches 0 is dt·step·(n + 1)(n/2 + f);
    set equal to |error| and solved for the largest n, then f. The continuous bound
    √(h² + 2 j e) − h (the shaper's) is up to j·dt²/8 short of this sum, so it can pass a target
    by that much — harmless for shaping, not for a velocity limit or a stop at zero."""
    u = abs(error) / (step * dt)
    n = math.floor((math.sqrt(1.0 + 8.0 * u) - 1.0) / 2.0)
    return (n + min(1.0, max(0.0, u / (n + 1) - n / 2.0))) * step


class _Axis:
    """One axis (v or ω): |a| ≤ a_max, |Δa| ≤ j·dt per command, never past a target it can reach."""

    __slots__ = ("a_max", "j_max", "x", "a")

    def __init__(self, a_max: float, j_max: float):
        self.a_max, self.j_max, self.x, self.a = a_max, j_max, 0.0, 0.0

    def step(self, target: float, dt: float) -> None:
        e, step = target - self.x, self.j_max * dt
        want = min(max(e / dt, -self.a_max), self.a_max)
        want = math.copysign(min(abs(want), braking_bound(e, step, dt)), e) if e else 0.0
        self.a = min(max(want, self.a - step), self.a + step)
        x = self.x + self.a * dt
        self.x = target if abs(x - target) <= 1e-12 * max(1.0, abs(target)) else x  # rounding, not motion


@dataclass(frozen=True)
class AxisLimits:
    max_velocity: float
    min_velocity: float
    max_acceleration: float
    max_deceleration: float
    max_jerk: float

    @classmethod
    def from_dict(cls, data: dict, key: str) -> "AxisLimits":
        names = [f.name for f in fields(cls)]
        unknown = sorted(set(data) - set(names))
        missing = [n for n in names if data.get(n) is None]
        if unknown or missing:
            raise HhiError(f"{key}: {'unknown ' + ', '.join(unknown) if unknown else 'missing ' + ', '.join(missing)} "
                           f"(expected {', '.join(names)})")
        lim = cls(**{n: float(data[n]) for n in names})
        if not (lim.max_velocity > 0 and lim.min_velocity <= 0):
            raise HhiError(f"{key}: expected max_velocity > 0 and min_velocity ≤ 0 "
                           f"(got {lim.max_velocity}, {lim.min_velocity})")
        if not (lim.max_acceleration > 0 and lim.max_deceleration >= lim.max_acceleration and lim.max_jerk > 0):
            raise HhiError(f"{key}: expected max_acceleration > 0, max_deceleration ≥ max_acceleration (a stop may "
                           f"brake harder than a start, never softer) and max_jerk > 0")
        return lim


@dataclass(frozen=True)
class EnvelopeConfig:
    """Built from conf/envelope/<name>.yaml only: no limit, timeout or guard time has a default here,
    so what a robot is served with is what its YAML says (tests/test_defaults_from_yaml.py)."""

    linear: AxisLimits
    angular: AxisLimits
    limited_fraction: float
    timeout_s: float
    healthy_s: float
    clear_s: float
    stop_after_s: float

    @classmethod
    def from_dict(cls, data: dict, key: str = "envelope") -> "EnvelopeConfig":
        d = dict(data)

        def value(*path: str) -> float:
            node = d
            for name in path:
                node = node.get(name) if isinstance(node, dict) else None
            if node is None:
                raise HhiError(f"{key}.{'.'.join(path)}: missing (conf/envelope/walking.yaml has every key of an "
                               f"envelope)")
            try:
                return float(node)
            except (TypeError, ValueError):
                raise HhiError(f"{key}.{'.'.join(path)}={node!r}: expected a number") from None

        cfg = cls(AxisLimits.from_dict(dict(d.get("linear") or {}), f"{key}.linear"),
                  AxisLimits.from_dict(dict(d.get("angular") or {}), f"{key}.angular"),
                  limited_fraction=value("limited_fraction"),
                  timeout_s=value("watchdog", "timeout_ms") / 1000,
                  healthy_s=value("watchdog", "healthy_ms") / 1000,
                  clear_s=value("guard", "clear_ms") / 1000,
                  stop_after_s=value("guard", "stop_after_s"))
        if not 0 < cfg.limited_fraction <= 1:
            raise HhiError(f"{key}.limited_fraction={cfg.limited_fraction}: expected a fraction in (0, 1]")
        if not (cfg.timeout_s > 0 and cfg.healthy_s >= 0 and cfg.clear_s >= 0):
            raise HhiError(f"{key}.watchdog: expected timeout_ms > 0 and healthy_ms ≥ 0")
        if not (cfg.stop_after_s > cfg.clear_s and math.isfinite(cfg.stop_after_s)):
            raise HhiError(f"{key}.guard.stop_after_s={cfg.stop_after_s:g}: expected a finite number of seconds longer "
                           f"than clear_ms ({cfg.clear_s * 1000:g} ms): how long out-of-distribution input may last "
                           f"before the robot stops")
        return cfg


class Envelope:
    """Feed it what happened (``sample``, ``fault``, ``out_of_distribution``, ``stop``,
    ``resume``); ``step`` gives each command. ``dt`` is the command period."""

    def __init__(self, cfg: EnvelopeConfig, dt: float):
        self.cfg, self.dt = cfg, float(dt)
        self._axes = (_Axis(cfg.linear.max_acceleration, cfg.linear.max_jerk),
                      _Axis(cfg.angular.max_acceleration, cfg.angular.max_jerk))
        self.state = STOPPED
        self.latched = False
        # drained by the loop after every command; bounded for a caller that never drains it
        self.events: deque[tuple[float, str, str]] = deque(maxlen=EVENTS_KEPT)
        self.counts = {"faults": 0, "timeouts": 0, "out_of_distribution": 0, "limited_commands": 0, "clipped": 0,
                       "guard_stops": 0, **{f"to_{s}": 0 for s in STATES}}
        self._last_sample: float | None = None
        self._healthy_since: float | None = None
        self._ood_at = -math.inf
        self._ood_since = -math.inf  # the start of the current out-of-distribution episode
        self._last_step = math.inf  # when the last command was made (none yet: no stall to judge)
        self._timed_out = False
        self._in_fault = False

    # -- what happened ------------------------------------------------------------------
    def _event(self, now: float, kind: str, detail: str = "") -> None:
        self.events.append((now, kind, detail))

    def _go(self, now: float, state: str, why: str) -> None:
        if state != self.state:
            self._event(now, f"state:{state}", f"from {self.state}: {why}")
            self.counts[f"to_{state}"] += 1
            self.state = state

    def sample(self, received: float) -> None:
        """A healthy sample arrived; ``received``: when it reached the kernel (host monotonic s)."""
        self._last_sample = received
        self._timed_out = self._in_fault = False
        if self._healthy_since is None:
            self._healthy_since = received

    def fault(self, now: float, kind: str, detail: str = "", *, arrived: bool = False,
              received: float | None = None) -> None:
        """Something the robot must not act on: stop, and restart the healthy clock. ``arrived``:
        an unhealthy sample came (the stream is alive, so it is not also a timeout), at
        ``received`` (its kernel stamp; ``now`` if not given)."""
        if arrived:
            self._last_sample = now if received is None else received
        if not self._in_fault or kind == "timeout":
            self._event(now, f"fault:{kind}", detail)  # the first of an episode, not every sample of it
        self._in_fault = True
        self._healthy_since = None
        self.counts["faults"] += 1
        if self.state in (RUN, LIMITED):
            self._go(now, STOPPING, kind)

    def out_of_distribution(self, now: float, detail: str = "") -> None:
        self.counts["out_of_distribution"] += 1
        if now - self._ood_at >= self.cfg.clear_s:  # one event per episode, not per sample
            self._event(now, "guard", detail)
            self._ood_since = now
        self._ood_at = now
        if now - self._ood_since >= self.cfg.stop_after_s and not self.latched:
            # slowed for stop_after_s and still unlike its training: stop, and wait for a person
            self.counts["guard_stops"] += 1
            self.stop(now, f"guard: out of distribution for {(now - self._ood_since) * 1000:.0f} ms ({detail})")
        elif self.state == RUN:
            self._go(now, LIMITED, "inputs out of the decoder's training distribution")

    def stop(self, now: float, why: str = "stop requested") -> None:
        self.latched = True
        self._event(now, "stop", why)
        if self.state in (RUN, LIMITED):
            self._go(now, STOPPING, why)

    def resume(self, now: float) -> None:
        if self.latched:
            self._event(now, "resume", "")
        self.latched = False
        self._ood_since = self._ood_at = -math.inf  # a guard stop's episode is over: slowed first, again

    def halt(self, now: float, why: str) -> None:
        """The loop is ending abnormally: zero at once (no braking), ``stopped``, latched."""
        self.latched = True
        for ax in self._axes:
            ax.x = ax.a = 0.0
        self._go(now, STOPPED, why)

    def check_age(self, now: float, received: float) -> None:
        """The sample about to be commanded reached the kernel at ``received``: older than the
        timeout, it is a timeout (a backlog after the loop stalled), never a command."""
        if now - received > self.cfg.timeout_s:
            self._timeout(now, f"the sample to command arrived {(now - received) * 1000:.0f} ms ago")

    def _timeout(self, now: float, detail: str) -> None:
        if not self._timed_out:
            self._timed_out = True
            self.counts["timeouts"] += 1
            self.fault(now, "timeout", detail)
        self._healthy_since = None

    # -- per command ----------------------------------------------------------------------
    def _update(self, now: float, ready: bool) -> None:
        if self._last_sample is None:
            self._healthy_since = None
        elif now - self._last_sample > self.cfg.timeout_s:
            self._timeout(now, f"no sample for {(now - self._last_sample) * 1000:.0f} ms")
        if self.state == STOPPING and all(ax.x == 0.0 and ax.a == 0.0 for ax in self._axes):
            self._go(now, STOPPED, "at rest")
        if self.state == STOPPED and not self.latched and ready and self._healthy_since is not None \
                and now - self._healthy_since >= self.cfg.healthy_s:
            self._go(now, RUN, f"healthy for {(now - self._healthy_since) * 1000:.0f} ms")
        recent = now - self._ood_at < self.cfg.clear_s
        if self.state == RUN and recent:
            self._go(now, LIMITED, "inputs out of the decoder's training distribution")
        elif self.state == LIMITED and not recent:
            self._go(now, RUN, f"in distribution for {self.cfg.clear_s * 1000:.0f} ms")

    def step(self, target_v: float, target_w: float, now: float, ready: bool = True) -> tuple[float, float, str]:
        """The command (v, ω, state) for a target twist; ``ready`` is False while the decoder
        has no full window (its NaN), which holds the robot stopped, or stops it if moving."""
        if self.state in (RUN, LIMITED) and not (ready and math.isfinite(target_v) and math.isfinite(target_w)):
            self.fault(now, "decoder", "no finite twist from the decoder")
        if self.state in (RUN, LIMITED) and now - self._last_step > self.cfg.timeout_s:
            # the robot went that long on its last command, unsupervised: the loop stalled
            self._timeout(now, f"no command for {(now - self._last_step) * 1000:.0f} ms (the loop stalled)")
        self._last_step = now
        self._update(now, ready)
        moving = self.state in (RUN, LIMITED)
        scale = self.cfg.limited_fraction if self.state == LIMITED else 1.0
        out = []
        for ax, lim, target in zip(self._axes, (self.cfg.linear, self.cfg.angular), (target_v, target_w)):
            ax.a_max = lim.max_deceleration if self.state == STOPPING else lim.max_acceleration
            goal = min(max(target, scale * lim.min_velocity), scale * lim.max_velocity) if moving else 0.0
            ax.step(goal, self.dt)
            if not lim.min_velocity <= ax.x <= lim.max_velocity:  # cannot happen; the last resort if it does
                self.counts["clipped"] += 1
                ax.x = min(max(ax.x, lim.min_velocity), lim.max_velocity)
                ax.a = 0.0
            out.append(ax.x)
        if self.state == LIMITED:
            self.counts["limited_commands"] += 1
        return out[0], out[1], self.state

    @property
    def twist(self) -> tuple[float, float]:
        return self._axes[0].x, self._axes[1].x
