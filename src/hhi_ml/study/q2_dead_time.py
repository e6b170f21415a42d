"""Q2's dead time: the follower's per participant, and what the study's best shift is made of.

Per participant, the follower's dead time from wrench to body motion (:mod:`hhi_ml.study.dead_time`)
with its bootstrap interval, from the follower's body when the data have it (``follower_body``),
else from the handle (``handle``); with the follower's body, the same estimator is also run on the
handle's channels, to show what those alone say. Beside it, the best shift taken apart: the
labelling controller's lag (a step through the labeller: its half-rise time) and the best shift of one instantaneous
linear decoder (least squares on the six axes, the force taken d ms earlier) fitted to the labels,
to the handle's own velocity and to the follower's body velocity — so the part of the shift the
controller adds, and the part the handle's motion carries, stand beside the follower's response
lag (the true τ + T in simulation).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
from scipy.stats import spearmanr

from hhi_ml.dataset.schema import FOLLOWER, WRENCH
from hhi_ml.errors import HhiError
from hhi_ml.study.dead_time import fit_dead_time, source_of, trials_from_frame
from hhi_ml.study.dead_time_kernel import fit_kernel_dead_time

#: the two estimators of the follower's dead time, by the name results.json gives them
#: (``q2.<P>.dead_time_method``): the regularised impulse response's onset, which assumes no
#: response family, and the Hammerstein fit, whose linear block is of first or second order
ESTIMATORS = {"kernel": fit_kernel_dead_time, "hammerstein": fit_dead_time}
RESAMPLE = ("auto", "block", "trial")

#: the labels' outputs and the estimator's, and the simulator's time constant of each
OUTPUTS = {"v": ("speed", "speed_tau"), "omega": ("turn_rate", "turn_tau")}


def labeller_options(labelling: Mapping) -> dict:
    """``label_trial`` keyword arguments from a manifest's ``labelling`` (the robot config used)."""
    from hhi_ml.robot.controllers import Gains
    from hhi_ml.robot.unicycle import DiffDriveRobot

    r = dict(labelling or {})
    robot = DiffDriveRobot(**{k: (None if r[k] is None else float(r[k])) for k in
                              ("track", "wheel_radius", "wheel_speed_max", "wheel_accel_max") if k in r})
    return {"robot": robot, "gains": Gains(**{k: float(v) for k, v in (r.get("gains") or {}).items()}),
            "controller": str(r.get("controller", "kanayama")), "smoothing_s": float(r.get("smoothing_s", 0.15))}


def _half_rise_s(t: np.ndarray, response: np.ndarray, t0: float) -> float | None:
    """Time after ``t0`` at which a unit step's response first reaches one half (linearly
    interpolated); None if it never does (a labeller that cannot follow the step)."""
    reached = np.flatnonzero((t >= t0 - 1.0) & (response >= 0.5))
    if not reached.size:
        return None
    i = int(reached[0])
    return float(t[i - 1] + (0.5 - response[i - 1]) / (response[i] - response[i - 1]) * (t[i] - t[i - 1]) - t0)


def controller_lag_ms(options: dict, rate_hz: float) -> dict[str, float]:
    """The labeller's lag [ms] from a step: how long after a step in the handle's speed (0 → 1.2 m/s)
    or turn rate (0 → 0.5 rad/s at 1 m/s) the labels reach half of it (the delay time of the step
    response; the reference's zero-phase smoothing puts the half at the step itself)."""
    from hhi_ml.robot.labelling import label_trial

    t = np.arange(int(12 * rate_hz)) / rate_hz
    t0 = 4.0
    after = np.maximum(t - t0, 0.0)
    labels, _ = label_trial(t, 1.2 * after, np.zeros_like(t), **options)
    lag_v = _half_rise_s(t, labels["v"] / 1.2, t0)
    w = 0.5  # a path straight until t0, then an arc at 1 m/s (its position exact, no integration lag)
    x = np.where(t < t0, t, t0 + np.sin(w * after) / w)
    y = np.where(t < t0, 0.0, (1 - np.cos(w * after)) / w)
    labels, _ = label_trial(t, x, y, **options)
    lag_w = _half_rise_s(t, labels["omega"] / w, t0)
    return {o: None if lag is None else 1000.0 * lag for o, lag in (("v", lag_v), ("omega", lag_w))}


def shift_lags_ms(wrench: list[np.ndarray], velocities: list[np.ndarray], rate_hz: float,
                  max_ms: float = 300.0) -> np.ndarray:
    """Best shift [ms] of an instantaneous linear decoder per velocity column: the d maximising the
    pooled R² of velocity(t) on [1, wrench(t − d)] within trials (parabola-refined), d in whole samples.
    ``velocities``: per trial (n, k); returns (k,)."""
    S = int(round(max_ms * rate_hz / 1000.0))
    y = np.concatenate([v[S:] for v in velocities])
    ss = np.sum((y - y.mean(0)) ** 2, axis=0)
    r2 = []
    for d in range(S + 1):
        A = np.concatenate([np.column_stack([np.ones(len(w) - S), w[S - d:len(w) - d]]) for w in wrench])
        beta = np.linalg.solve(A.T @ A + 1e-9 * np.eye(A.shape[1]), A.T @ y)
        r2.append(1.0 - np.sum((y - A @ beta) ** 2, axis=0) / ss)
    r2 = np.array(r2)  # (S+1, k)
    out = []
    for c in r2.T:
        i = int(np.argmax(c))
        shift = float(i)
        if 0 < i < S and (den := c[i - 1] - 2 * c[i] + c[i + 1]) < 0:
            shift = i + 0.5 * (c[i - 1] - c[i + 1]) / den
        out.append(shift * 1000.0 / rate_hz)
    return np.array(out)


def _velocities(frame, rate_hz: float, smoothing_s: float):
    """Per trial: the wrench, the labels, and the handle's (and the follower body's) reference velocity."""
    from hhi_ml.robot.reference import reference_from_path

    body = all(c in frame.columns for c in FOLLOWER)
    out = {"wrench": [], "labels": [], "handle": [], "follower": []}
    for _, g in frame.groupby(["block", "trial"], sort=False):
        t = g["time"].to_numpy(float)
        out["wrench"].append(g[[c for c in WRENCH if c in g.columns]].to_numpy(float))  # the channels it has
        if {"v", "omega"} <= set(g.columns):  # labelled
            out["labels"].append(g[["v", "omega"]].to_numpy(float))
        ref = reference_from_path(t, g["X"].to_numpy(float), g["Y"].to_numpy(float), smoothing_s=smoothing_s)
        out["handle"].append(np.column_stack([ref["v_r"], ref["omega_r"]]))
        if body:
            ref = reference_from_path(t, g["follower_X"].to_numpy(float), g["follower_Y"].to_numpy(float),
                                      smoothing_s=smoothing_s)
            out["follower"].append(np.column_stack([ref["v_r"], ref["omega_r"]]))
    return out


def resampling_units(frame, meta: Mapping, resample: str = "auto") -> list | None:
    """The bootstrap's unit per trial (in ``groupby(["block", "trial"])`` order): its block when the
    participant's data came through an importer (``auto``: dataset.json has the importer's
    ``provenance``) — force and motion are aligned once per block there, so one alignment lag shifts
    all of a block's trials together and they are not independent draws — else None (trials)."""
    if resample not in RESAMPLE:
        raise HhiError(f"study.q2.dead_time.resample={resample}: expected {', '.join(RESAMPLE)}")
    if resample == "trial" or (resample == "auto" and not (meta or {}).get("provenance")):
        return None
    return [int(block) for (block, _), _ in frame.groupby(["block", "trial"], sort=False)]


def participant(frame, rate_hz: float, truth: Mapping, options: dict, *, source: str | None = None,
                max_delay_ms: float = 300.0, n_boot: int = 200, outputs=tuple(OUTPUTS), method: str = "hammerstein",
                units: list | None = None, alt_n_boot: int = 0) -> dict:
    """Both estimators' dead times (``method`` the headline, with ``n_boot`` draws; the other under
    ``dead_time_alt``, with ``alt_n_boot``), with the follower's body also the headline's handle-only
    estimate, and the shift lags."""
    if method not in ESTIMATORS:
        raise HhiError(f"study.q2.dead_time.method={method}: expected {' or '.join(ESTIMATORS)}")
    source = source or source_of(frame)
    (other,) = set(ESTIMATORS) - {method}
    kw = {"max_delay_ms": max_delay_ms, "units": units}
    trials = trials_from_frame(frame, rate_hz, source)  # one per source, for both estimators
    fits = {method: ESTIMATORS[method](*trials, rate_hz, n_boot=n_boot, **kw),
            other: ESTIMATORS[other](*trials, rate_hz, n_boot=alt_n_boot, **kw)}
    est, first_order, alt = fits[method], fits["hammerstein"], fits[other]
    out = {"dead_time_ms": est["dead_time_ms"], "dead_time_interval": est["interval"], "dead_time_source": source,
           "dead_time_method": method, "dead_time_unit": est["unit"], "dead_time_n_units": est["n_units"],
           "dead_time_by_output": est["by_output"], "dead_time_at_limit": est["at_limit"],
           "dead_time_n_trials": est["n_trials"],
           # the Hammerstein fit's time constants (T, or 2ζ/ω of a second-order block: its impulse
           # response's centroid), whichever estimator is the headline (τ̂ + T̂ below)
           "dead_time_time_constants_s": first_order["time_constants_s"],
           "dead_time_alt": {"method": other, "dead_time_ms": alt["dead_time_ms"], "dead_time_interval": alt["interval"],
                             "by_output": alt["by_output"], "unit": alt["unit"], "n_units": alt["n_units"],
                             "at_limit": alt["at_limit"]}}
    if source == "follower_body":
        handle = ESTIMATORS[method](*trials_from_frame(frame, rate_hz, "handle"), rate_hz, n_boot=n_boot, **kw)
        out.update(handle_dead_time_ms=handle["dead_time_ms"], handle_dead_time_interval=handle["interval"])
    series = _velocities(frame, rate_hz, options["smoothing_s"])
    names = [name for name in ("labels", "handle", "follower") if series[name]]
    shifts = shift_lags_ms(series["wrench"], [np.hstack(v) for v in zip(*(series[n] for n in names))], rate_hz,
                           max_delay_ms).reshape(len(names), 2)  # (signal, v|ω)
    lags = {}
    for j, o in enumerate(OUTPUTS):
        if o not in outputs:
            continue
        lags[o] = {name: float(shifts[i, j]) for i, name in enumerate(names)}
        name, tau_key = OUTPUTS[o]
        if truth.get("delay_ms") is not None and truth.get(tau_key) is not None:
            lags[o]["true_response"] = float(truth["delay_ms"] + 1000.0 * truth[tau_key])
        lags[o]["estimated_response"] = float(first_order["dead_time_ms"] + 1000.0 * first_order["time_constants_s"][name])
    out["shift_lags_ms"] = lags
    return out


def agreement(truth: list, estimates: list) -> dict:
    """Median absolute error [ms] and Spearman's ρ of estimates against the truth (None where undefined)."""
    pairs = [(t, e) for t, e in zip(truth, estimates) if t is not None and e is not None]
    if not pairs:
        return {"median_abs_error_ms": None, "spearman": None, "n": 0}
    t, e = (np.array(v, float) for v in zip(*pairs))
    rho = spearmanr(t, e).statistic if len(pairs) >= 3 and np.ptp(e) > 0 and np.ptp(t) > 0 else np.nan
    return {"median_abs_error_ms": float(np.median(np.abs(e - t))), "spearman": None if np.isnan(rho) else float(rho),
            "n": len(pairs)}


def coverage(truth: list, intervals: list) -> dict:
    """How many 95 % intervals contain the truth, of those with both, and their median width [ms]."""
    pairs = [(t, i) for t, i in zip(truth, intervals) if t is not None and i is not None]
    if not pairs:
        return {"covered": None, "n": 0, "median_width_ms": None}
    return {"covered": sum(lo <= t <= hi for t, (lo, hi) in pairs), "n": len(pairs),
            "median_width_ms": float(np.median([hi - lo for _, (lo, hi) in pairs]))}


def robustness(results: dict, people: list[str]) -> dict:
    """Per estimator (the headline first): agreement with the truth and coverage of its intervals."""
    truth = [results[p].get("true_delay_ms") for p in people]
    head = results[people[0]]["dead_time_method"]
    alt = results[people[0]]["dead_time_alt"]["method"]
    return {head: {**agreement(truth, [results[p]["dead_time_ms"] for p in people]),
                   **coverage(truth, [results[p]["dead_time_interval"] for p in people])},
            alt: {**agreement(truth, [results[p]["dead_time_alt"]["dead_time_ms"] for p in people]),
                  **coverage(truth, [results[p]["dead_time_alt"]["dead_time_interval"] for p in people])}}


def scatter_plot(results: dict, people: list[str]):
    from hhi_ml import plots

    fig, ax = plots.plt.subplots(figsize=(4.8, 4.4))
    truth = [results[p]["true_delay_ms"] for p in people]
    top = max([t for t in truth if t is not None] + [50.0]) * 1.3
    for key, label, marker in (("dead_time_ms", "from the follower's body", "o"), ("handle_dead_time_ms", "handle only", "x")):
        pts = [(t, results[p].get(key), results[p].get(key.replace("_ms", "_interval"))) for p, t in zip(people, truth)
               if t is not None and results[p].get(key) is not None]
        if key == "dead_time_ms" and pts and results[people[0]]["dead_time_source"] == "handle":
            label = "handle only"
        for t, e, ci in pts:
            if ci:
                ax.plot([t, t], ci, "-", color="C0" if marker == "o" else "C3", lw=1)
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker, color="C0" if marker == "o" else "C3", label=label)
    ax.plot([0, top], [0, top], ":", color="grey", lw=1)
    ax.set(xlabel="true dead time [ms]", ylabel="estimated dead time [ms]", xlim=(0, top), ylim=(-5, max(top, 60)),
           title="follower's dead time against the truth\n(bars: 95 % bootstrap over trials)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _ms(value, interval=None) -> str:
    if value is None:
        return "–"
    return f"{round(value)}" + (f" [{round(interval[0])}, {round(interval[1])}]" if interval else "")  # no "-0"


def _rho(value) -> str:
    return "n/a" if value is None else f"{value:+.2f}"


def markdown(results: dict, people: list[str], controller: dict, stats: dict, labels: Mapping[str, str],
             figure: str) -> list[str]:
    """The report's dead-time part: the estimates against the truth, then the best shift taken apart."""
    from hhi_ml.tables import to_markdown
    import pandas as pd

    sources = sorted({results[p]["dead_time_source"] for p in people})
    rows = []
    for p in people:
        r = results[p]
        by, tc = r["dead_time_by_output"], r["dead_time_time_constants_s"]
        alt = r["dead_time_alt"]
        rows.append({"participant": p, "true delay [ms]": _ms(r.get("true_delay_ms")),
                     f"dead time [ms] (95 %), {r['dead_time_method']}": _ms(r["dead_time_ms"], r["dead_time_interval"]),
                     f"{alt['method']} [ms] (95 %)": _ms(alt["dead_time_ms"], alt["dead_time_interval"]),
                     "source": r["dead_time_source"],
                     "speed / turn rate alone [ms]": f"{by['speed']:.0f} / {by['turn_rate']:.0f}",
                     "time constant speed / turn [s]": f"{tc['speed']:.2f} / {tc['turn_rate']:.2f}",
                     "handle only [ms] (95 %)": _ms(r.get("handle_dead_time_ms"), r.get("handle_dead_time_interval")),
                     "FIR onset [ms]": _ms(r.get("fir_onset_ms"))})
    head, units = results[people[0]]["dead_time_method"], sorted({results[p]["dead_time_unit"] for p in people})
    md = ["### The follower's dead time", "",
          "From the wrench to the follower's own motion in closed loop, by two estimators (method, assumptions and "
          "limits in [docs/q2.md](../../docs/q2.md)). `kernel` (`study/dead_time_kernel.py`): the onset of a "
          "regularised impulse response from the wrench in the follower's frame to its speed and turn rate — it "
          "assumes a causal, stable, linearised response that starts at the dead time, not its shape. `hammerstein` "
          "(`study/dead_time.py`): speed and turn rate as first- or second-order responses (by BIC) of a static "
          "nonlinearity of the wrench after one shared dead time, the gait partialled out — two response families. "
          f"**Headline: `{head}`** (`study.q2.dead_time.method`; why, and how far each held on followers of other "
          "families: docs/q2.md, \"Robustness, measured\"). Intervals: 95 % bootstrap over "
          f"{' and '.join(u + 's' for u in units)} (`kernel` refits every fitted part per draw; `hammerstein` its "
          "dead time and linear block, its noise model and knots held at the data's, the interval widened by its two "
          "outputs' disagreement and half a sample). "
          f"Source: {', '.join(f'`{s}`' for s in sources)} (`follower_body`: the follower's trunk, a second rigid "
          f"body; `handle`: the handle's own pose, when the data have no body) ([scatter](figures/{figure})).", "",
          to_markdown(pd.DataFrame(rows).set_index("participant")), ""]
    if all(results[p].get("true_delay_ms") is not None for p in people):
        md += robustness_markdown(results, people)
    est, handle, fir = stats.get("estimate", {}), stats.get("handle", {}), stats.get("fir_onset", {})
    if est.get("n"):
        text = (f"Against the simulator's true delays the estimate ({', '.join(sources)}) is off by a median "
                f"{est['median_abs_error_ms']:.1f} ms, Spearman ρ {_rho(est['spearman'])} (n = {est['n']}).")
        if handle.get("n") and "follower_body" in sources:
            values = [results[p]["handle_dead_time_ms"] for p in people]
            span = _ms(min(values)) if round(min(values)) == round(max(values)) else f"{_ms(min(values))}–{_ms(max(values))}"
            text += (f" The same estimator on the handle's channels alone gives {span} ms "
                     f"(median error {handle['median_abs_error_ms']:.0f} ms, ρ {_rho(handle['spearman'])}):")
        if handle.get("n") or sources == ["handle"]:
            text += (" from the handle the delay is not identifiable — the handle moves mostly with the leader's "
                     "hand, which moves force and handle together at lag 0, so the follower's own delayed response "
                     "is hidden there.")
        if fir.get("n"):
            text += (f" The FIR onset on the handle's kinematics (`study/delay.py`) is off by "
                     f"{fir['median_abs_error_ms']:.0f} ms (ρ {_rho(fir['spearman'])}).")
        md += [text, ""]
    rows = []
    for p in people:
        for o in (o for o in OUTPUTS if o in results[p]["shift_lags_ms"] and o in labels):
            lag = results[p]["shift_lags_ms"][o]
            best = results[p]["by_output"].get(o, {}).get("best_delay_ms")
            rows.append({"participant": p, "output": labels.get(o, o), "best shift (decoder) [ms]": _ms(best),
                         "controller lag [ms]": _ms(controller.get(o)),
                         "linear: labels [ms]": _ms(lag.get("labels")), "linear: handle [ms]": _ms(lag.get("handle")),
                         "linear: follower body [ms]": _ms(lag.get("follower")),
                         "follower τ+T true [ms]": _ms(lag.get("true_response")),
                         "τ̂+T̂ [ms]": _ms(lag.get("estimated_response"))})
    if rows:
        md += ["### What the best shift is made of", "",
               "Beside each best shift: the labelling controller's lag (how long after a step in the handle's "
               "speed or turn rate this dataset's labeller's output reaches half of it), and the best shift of "
               "one instantaneous linear decoder (least squares on the six axes) fitted to the labels, to the "
               "handle's own velocity (the labeller's reference) and to the follower's body velocity; last, the "
               "follower's response lag, dead time plus time constant (true, and as estimated above).", "",
               to_markdown(pd.DataFrame(rows).set_index(["participant", "output"])), ""]
        md += [_decomposition_sentence(results, people, controller, labels), ""]
    return md


def robustness_markdown(results: dict, people: list[str]) -> list[str]:
    """The robustness table of a simulated cohort: each estimator against the truth, its intervals' coverage."""
    from hhi_ml.tables import to_markdown
    import pandas as pd

    families = sorted({str(results[p].get("follower_model") or "first_order") for p in people})
    rows = [{"estimator": name + (" (headline)" if i == 0 else ""), "median abs error [ms]": _ms(r["median_abs_error_ms"]),
             "Spearman ρ": _rho(r["spearman"]),
             "95 % intervals containing the truth": "–" if not r["n"] else f"{r['covered']} of {r['n']}",
             "median width [ms]": _ms(r["median_width_ms"])}
            for i, (name, r) in enumerate(robustness(results, people).items())]
    return [f"Against the simulator's truth, on this cohort's follower family ({', '.join(f'`{f}`' for f in families)}; "
            "every family, over 50 cohorts each: docs/q2.md, `make bench ARGS=dead_time_coverage`):", "",
            to_markdown(pd.DataFrame(rows).set_index("estimator")), ""]


def _decomposition_sentence(results, people, controller, labels) -> str:
    parts = []
    for o in (o for o in OUTPUTS if o in labels):
        lags = [results[p]["shift_lags_ms"].get(o, {}) for p in people]
        best = [results[p]["by_output"].get(o, {}).get("best_delay_ms") for p in people]
        med = {k: (float(np.median(v)) if (v := [x[k] for x in lags if x.get(k) is not None]) else None)
               for k in ("labels", "handle", "follower", "true_response", "estimated_response")}
        if med["handle"] is None:
            continue
        best_med = float(np.median([b for b in best if b is not None])) if any(b is not None for b in best) else None
        text = (f"For {labels.get(o, o)}: the labeller adds {_ms(controller.get(o, 0.0))} ms; the linear decoder "
                f"peaks at {_ms(med['handle'])} ms on the handle's velocity and {_ms(med['labels'])} ms on the labels"
                + (f" (the study's decoder: {_ms(best_med)} ms, medians)" if best_med is not None else " (medians)"))
        response = med["true_response"] if med["true_response"] is not None else med["estimated_response"]
        if med["follower"] is not None:
            text += f", {_ms(med['follower'])} ms on the follower's body, whose response lag τ + T is {_ms(response)} ms"
        parts.append(text + ".")
    return (" ".join(parts) + " The best shift is how far the handle's motion lags the force — set mostly by the "
            "leader's hand, which moves the handle first, and by the follower's response only through its share of "
            "the handle — plus the controller's lag; it is not the follower's dead time.") if parts else ""
