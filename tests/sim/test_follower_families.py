"""The follower families of the simulated cohort (issue 22 item 1, ``cohort.follower.model``).

Each family's law against its closed form, called directly (no walk); its wiring in the walker
where the law alone cannot show it (the trunk's yaw); what dataset.json records; that the first
order is the cohort it always was; and that every family keeps the labels in the study's ranges.
The families' module is imported inside the tests, so on a commit without it each test fails on
its own: the capability is absent.
"""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest

from hhi_ml.errors import HhiError
from hhi_ml.sim.cohort import simulate_clean, simulate_cohort
from hhi_ml.sim.participant import MIN_MARGIN_DEG, RANGES, Participant

DT = 0.002
FAMILIES = ("second_order", "gait_yaw", "varying_delay", "directional")


def _person(**changes) -> dict[str, np.ndarray]:
    """One trial's parameters (the middle of every range, with ``changes``) as the walker's arrays."""
    values = {k: (lo + hi) / 2 for k, (lo, hi, _, _) in RANGES.items()} | changes
    return {k: np.array([float(v)]) for k, v in values.items()}


def _step(law_step, steps: int) -> np.ndarray:
    """The response to a unit command step at t = 0 (one trial), sampled before each step."""
    x, out = np.zeros(1), np.zeros(steps)
    for k in range(steps):
        out[k] = x[0]
        x = law_step(x, np.ones(1))
    return out


def test_first_order_step_response_is_one_minus_exp():
    from hhi_ml.sim.followers import FirstOrder

    law = FirstOrder(_person(speed_tau=0.4, turn_tau=0.2), 10, DT)
    t = np.arange(1500) * DT
    for response, tau in ((_step(law.speed, 1500), 0.4), (_step(law.turn, 1500), 0.2)):
        # explicit Euler's (1 − dt/T)^k against e^(−t/T): within dt/(2T)·e⁻¹ of it
        np.testing.assert_allclose(response, 1 - np.exp(-t / tau), atol=DT / tau)


@pytest.mark.parametrize("zeta", [0.35, 0.5, 0.7])
def test_second_order_overshoots_by_its_damping_at_its_peak_time(zeta):
    from hhi_ml.sim.followers import SECOND_ORDER_SPEED_C, SECOND_ORDER_TURN_C, SecondOrder

    P = _person(speed_tau=0.4, turn_tau=0.2, damping_ratio_speed=zeta, damping_ratio_turn=zeta)
    law = SecondOrder(P, 10, DT)
    for response, omega in ((_step(law.speed, 1500), SECOND_ORDER_SPEED_C / 0.4),
                            (_step(law.turn, 1500), SECOND_ORDER_TURN_C / 0.2)):
        root = math.sqrt(1 - zeta ** 2)
        assert response.max() - 1 == pytest.approx(math.exp(-zeta * math.pi / root), abs=0.005)
        assert np.argmax(response) * DT == pytest.approx(math.pi / (omega * root), abs=3 * DT)
        assert abs(response[-100:] - 1).max() < 0.01  # and settles on the command


def test_second_order_stability_is_checked_on_its_own_loops():
    from hhi_ml.sim.followers import family_rng
    from hhi_ml.sim.participant import draw_follower

    # a stiff velocity coupling (g_u·B = 2.1) is a stable first-order follower, not a second-order one
    stiff = Participant(**{k: float(v[0]) for k, v in _person(speed_gain=0.15, arm_damping=14.0).items()})
    family = {"damping_ratio_speed": 0.5, "damping_ratio_turn": 0.5}
    assert min(stiff.phase_margins().values()) >= MIN_MARGIN_DEG
    assert stiff.phase_margins("second_order", family)["speed"] < MIN_MARGIN_DEG
    for i in range(3):
        person, fam = draw_follower(np.random.default_rng([i]), DT, "second_order", family_rng(0, i))
        assert min(person.phase_margins("second_order", fam).values()) >= MIN_MARGIN_DEG


def test_a_varying_delay_is_checked_at_its_longest():
    base = Participant(**{k: float(v[0]) for k, v in _person(delay_ms=100.0).items()})
    longest = Participant(**{k: float(v[0]) for k, v in _person(delay_ms=130.0).items()})
    family = {"delay_variation": 0.3, "delay_wave_hz_1": 0.05, "delay_wave_hz_2": 0.1, "delay_wave_hz_3": 0.15}
    assert base.phase_margins("varying_delay", family) == longest.phase_margins()


def _wave_family(a=0.3, tau_ms=120.0) -> dict[str, np.ndarray]:
    waves = {"delay_wave_hz_1": 0.045, "delay_wave_hz_2": 0.09, "delay_wave_hz_3": 0.17,
             "delay_wave_phase_1": 0.3, "delay_wave_phase_2": 2.1, "delay_wave_phase_3": 4.4}
    return _person(delay_ms=tau_ms, delay_variation=a, **waves)


def _tau_closed_form(P, t: np.ndarray) -> np.ndarray:
    """τ(t) = τ̄ (1 + a s(t)), s: the three waves w mapped onto [−1, 1] by their extremes in the
    first 12 s (written out here, on a finer grid than the law's)."""
    def w(x):
        return sum(np.sin(2 * np.pi * P[f"delay_wave_hz_{j}"][0] * x + P[f"delay_wave_phase_{j}"][0]) for j in (1, 2, 3))
    span = w(np.linspace(0.0, 12.0, 120001))
    s = 2 * (w(t) - span.min()) / (span.max() - span.min()) - 1
    return P["delay_ms"][0] / 1000.0 * (1 + P["delay_variation"][0] * np.clip(s, -1, 1))


@pytest.mark.parametrize("t_force", [0.5, 3.0, 6.2, 9.7])
def test_a_varying_delay_answers_a_force_step_after_the_delay_at_that_time(t_force):
    from hhi_ml.sim.followers import VaryingDelay

    P = _wave_family()
    steps = 6000
    law = VaryingDelay(P, steps, DT)
    felt = (np.arange(steps) >= round(t_force / DT)).astype(float)  # a pull from t_force on
    u, started = np.zeros(1), None
    for k in range(steps):
        u = law.speed(u, felt[law.felt_at(k)])
        if u[0] > 0:
            started = k * DT
            break
    # the response starts at t₁ where t₁ − τ(t₁) reaches the step (τ changes slowly: |τ̇| ≪ 1)
    assert started - t_force == pytest.approx(_tau_closed_form(P, np.array([started]))[0], abs=1.5 * DT)


def test_a_varying_delay_swings_by_its_variation_about_its_mean():
    from hhi_ml.sim.followers import delay_steps

    P = _wave_family(a=0.25, tau_ms=100.0)
    t = np.arange(6000) * DT
    tau = delay_steps(P, 6000, DT)[:, 0] * DT
    # in whole steps, the law finding the extremes on a 10 ms grid: within one step of it
    np.testing.assert_allclose(tau, _tau_closed_form(P, t), atol=DT + 1e-9)
    assert tau.max() == pytest.approx(0.125, abs=DT) and tau.min() == pytest.approx(0.075, abs=DT)  # ±25 % in the walk
    # over walks (random phases) the dead time averages τ̄, which dataset.json records
    phases = np.random.default_rng(0).uniform(0, 2 * np.pi, (3, 400))
    many = _person(delay_ms=100.0, delay_variation=0.25, **{f"delay_wave_hz_{j}": 0.045 * j for j in (1, 2, 3)})
    many = {k: np.repeat(v, 400) for k, v in many.items()} | {f"delay_wave_phase_{j}": phases[j - 1] for j in (1, 2, 3)}
    assert delay_steps(many, 5000, DT).mean() * DT == pytest.approx(0.1, abs=0.002)
    assert abs(np.diff(_tau_closed_form(P, t))).max() / DT < 0.2  # slow: the response never runs backwards


def test_directional_gains_fall_for_oblique_pulls_and_differ_left_and_right():
    from hhi_ml.sim.followers import Directional

    P = _person(speed_gain=0.12, turn_gain=0.08, oblique_drop=0.4, turn_gain_left_right=1.44)
    law = Directional(P, 10, DT)
    angles = np.radians([0.0, 30.0, 60.0, 90.0, -45.0, 180.0])
    g_u, _ = law.gains(np.cos(angles) * 5.0, np.sin(angles) * 5.0)
    np.testing.assert_allclose(g_u, 0.12 * (1 - 0.4 * np.sin(angles) ** 2), rtol=1e-12)
    assert g_u[3] == pytest.approx(0.12 * 0.6)  # a pull at 90°: forward gain down by c
    _, left = law.gains(np.array([1.0]), np.array([2.0]))
    _, right = law.gains(np.array([1.0]), np.array([-2.0]))
    assert left[0] / right[0] == pytest.approx(1.44)  # ρ
    assert math.sqrt(left[0] * right[0]) == pytest.approx(0.08)  # about the participant's g_r


def test_gait_yaw_turns_the_recorded_trunk_at_half_the_step_frequency():
    from hhi_ml.sim.walker import TrialSpec, simulate_trials

    amplitude, phase0 = 5.0, 0.8
    P = _person(trunk_yaw_deg=amplitude, trunk_yaw_phase=phase0)
    spec = TrialSpec(path="zigzag", cruise_speed=1.3, drift_phase=0.4, gait_phase=1.0, leader_phase=2.0)
    run = simulate_trials([spec], P, dt=DT, follower_model="gait_yaw", record_leader=True)[0]
    psi = np.concatenate([[0.0], np.cumsum(run["r"][1:]) * DT])  # the walking direction integrates r
    yaw = run["follower_heading"] - psi  # the recorded trunk's heading about it
    g = np.clip(run["u"] / 1.2, 0.0, 1.3)
    cruise = slice(int(3.0 / DT), int(7.0 / DT))
    stride_hz = P["step_hz"][0] * np.mean(np.sqrt(run["u"][cruise] / 1.2)) / 2
    spectrum = np.abs(np.fft.rfft(yaw[cruise] - yaw[cruise].mean()))
    peak_hz = np.fft.rfftfreq(len(yaw[cruise]), DT)[np.argmax(spectrum)]
    assert peak_hz == pytest.approx(stride_hz, abs=0.25)  # the FFT's bin is 0.25 Hz
    # amplitude A·g(u): the oscillation over g has A's RMS
    rms = np.sqrt(np.mean((yaw[cruise] / g[cruise]) ** 2))
    assert rms * math.sqrt(2) == pytest.approx(math.radians(amplitude), rel=0.03)
    # the hand rides on the trunk: the handle's heading θ_H = w θ_L + (1 − w) ψ_T carries the yaw at lag 0
    w = P["leader_share"][0]
    np.testing.assert_allclose(run["heading"], w * run["leader"]["theta"] + (1 - w) * (psi + yaw), atol=1e-9)
    assert np.std(yaw[cruise]) > 0.5 * math.radians(amplitude)  # and there is a yaw to carry


@pytest.fixture(scope="module")
def people_of():
    """model → (people, families, specs) of 3 × 2 of seed 11, without integrating (draws only)."""
    import hhi_ml.sim.cohort as cohort

    out = {}
    real = cohort.simulate_trials
    try:
        cohort.simulate_trials = lambda specs, params, dt, follower_model: [{} for _ in specs]
        for model in ("first_order", *FAMILIES):
            c = cohort.simulate_clean(participants=3, blocks=2, seed=11, follower_model=model)
            out[model] = (c.people, c.families, c.specs, c.trial_families)
    finally:
        cohort.simulate_trials = real
    return out


@pytest.mark.parametrize("model", FAMILIES)
def test_every_family_walks_the_first_orders_trials(people_of, model):
    from hhi_ml.sim.followers import FAMILY_RANGES

    people, families, specs, per_trial = people_of[model]
    first_people, _, first_specs, _ = people_of["first_order"]
    # the family's draws never touch the participant's own stream: the same walks (a redrawn
    # person's own cruise speed scales them)
    for spec, first, owner in zip(specs, first_specs, np.repeat(range(3), 8)):
        assert (spec.path, spec.drift_phase, spec.gait_phase, spec.leader_phase) == \
            (first.path, first.drift_phase, first.gait_phase, first.leader_phase)
        assert spec.cruise_speed / people[owner].cruise_speed == \
            pytest.approx(first.cruise_speed / first_people[owner].cruise_speed, rel=1e-12)
    for person, first, family in zip(people, first_people, families):
        assert set(family) == set(FAMILY_RANGES[model])
        assert all(lo <= family[k] <= hi for k, (lo, hi, _, _) in FAMILY_RANGES[model].items())
        assert min(person.phase_margins(model, family).values()) >= MIN_MARGIN_DEG
        if model in ("gait_yaw",):
            assert person == first  # no loop of its own to destabilise: the same people
    if model == "varying_delay":
        assert len({t["delay_wave_phase_1"] for t in per_trial}) == len(per_trial)  # each walk its own waves


@pytest.fixture(scope="module")
def cohorts():
    """model → (manifest, frames) of 2 × 2 of seed 0 (the calibration file's cohort)."""
    return {}


def _cohort(cohorts, model):
    if model not in cohorts:
        cohorts[model] = simulate_cohort(participants=2, blocks=2, seed=0, follower_model=model)
    return cohorts[model]


@pytest.mark.parametrize("model", FAMILIES)
def test_the_truth_records_the_family_and_its_parameters(cohorts, model):
    from hhi_ml.sim.followers import FAMILY_RANGES
    from hhi_ml.sim.participant import truth_digest

    manifest, _ = _cohort(cohorts, model)
    assert manifest.provenance["follower_model"] == model
    assert set(FAMILY_RANGES[model]) <= set(manifest.provenance["parameter_ranges"])
    digests = set()
    for pid, meta in manifest.participants.items():
        truth = meta["truth"]
        assert truth["follower_model"] == model
        assert set(truth["follower"]) == set(FAMILY_RANGES[model])
        lo, hi = RANGES["delay_ms"][:2]
        assert lo <= truth["delay_ms"] <= hi and truth["delay_ms"] % 2 == 0  # τ̄ for a varying delay
        assert min(truth["phase_margins_deg"].values()) >= MIN_MARGIN_DEG
        if model == "varying_delay":
            phases = {"delay_wave_phase_1", "delay_wave_phase_2", "delay_wave_phase_3"}
            assert all(phases <= set(t) for t in truth["trials"])
        # a person of another family is another person for playback and training
        as_first = {k: v for k, v in truth.items() if k not in ("follower_model", "follower")}
        assert truth_digest(truth) != truth_digest(as_first)
        digests.add(truth_digest(truth))
    assert len(digests) == 2


def test_a_first_order_digest_is_what_it_was():
    from hhi_ml.sim.participant import truth_digest

    person = Participant.draw(np.random.default_rng(4), DT).to_dict()
    before = hashlib.sha256(json.dumps({k: round(float(person[k]), 6) for k in RANGES},
                                       sort_keys=True).encode()).hexdigest()[:16]  # the digest's formula before families
    assert truth_digest(person | {"follower_model": "first_order"}) == truth_digest(person) == before


def _digest(runs) -> str:
    h = hashlib.sha256()
    for run in runs:
        for key in ("X", "Y", "heading", "u", "r", "follower_X", "follower_Y", "follower_heading", "wrench"):
            h.update(np.round(run[key], 9).tobytes())
    return h.hexdigest()[:16]


# The integration of simulate_clean(1, 1, seed=0) (four trials) recorded on the commit before the
# families (af5c54d), whose walker knew one law only.
FIRST_ORDER_DIGEST = "026ff2fb4007e5ed"


@pytest.mark.parametrize("given", [False, True])
def test_the_first_order_is_the_cohort_it_was(given):
    # omitted, the cohort is the one before the families; named, it is the same cohort
    kwargs = {"follower_model": "first_order"} if given else {}
    assert _digest(simulate_clean(participants=1, blocks=1, seed=0, **kwargs).runs) == FIRST_ORDER_DIGEST


def test_an_unknown_family_is_one_line_naming_the_key(cli, tmp_path):
    with pytest.raises(HhiError, match=r"cohort\.follower\.model='third_order': expected one of first_order, "
                                       r"second_order, gait_yaw, varying_delay, directional"):
        simulate_clean(participants=1, blocks=1, follower_model="third_order")
    result = cli(["simulate", f"dataset.dir={tmp_path}/ds", "cohort.participants=1", "cohort.blocks=1",
                  "cohort.follower.model=third_order"])
    assert result.returncode == 2
    line = result.stderr.strip().splitlines()[-1]
    assert "cohort.follower.model='third_order'" in line and "directional" in line, line
    assert not (tmp_path / "ds").exists()


def test_a_clean_cohort_of_another_family_is_refused():
    from hhi_ml.sim.cohort import CleanCohort

    clean = CleanCohort(people=[None], specs=[], owners=[], keys=[], runs=[], rng_states=[], dt=DT, blocks=1,
                        seed=0, follower_model="second_order")
    with pytest.raises(ValueError, match="follower model second_order, not gait_yaw"):
        simulate_cohort(participants=1, blocks=1, seed=0, clean=clean, follower_model="gait_yaw")


# --- the calibration (tests/sim/test_calibration.py) on every family ---

def _study_range(key: str) -> tuple[float, float]:
    from hhi_ml.study.published import APPENDIX_A

    values = [row[key] for row in APPENDIX_A.values()]
    return min(values), max(values)


@pytest.mark.parametrize("model", FAMILIES)
def test_each_familys_labels_sit_in_the_study_range(cohorts, model):
    from hhi_ml.describe import window_signature
    from hhi_ml.robot.labelling import label_frame

    _, frames = _cohort(cohorts, model)
    for pid, frame in frames.items():
        sig = window_signature(label_frame(frame)[0])
        for name, key in (("v mean", "v_mean"), ("v std", "v_std"), ("ω std", "omega_std")):
            lo, hi = _study_range(key)
            assert lo <= sig[name] <= hi, (model, pid, name, sig[name], (lo, hi))
        lo, hi = _study_range("omega_mean")  # within the sampling noise of eight trials, as the default's
        assert lo - 0.05 <= sig["ω mean"] <= hi + 0.05, (model, pid, sig["ω mean"])
