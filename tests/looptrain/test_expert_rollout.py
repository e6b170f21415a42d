"""Loop training's parts: the expert's label, the mixed follower, the aggregate, the options."""

import math

import numpy as np
import pandas as pd
import pytest

from hhi_ml.errors import HhiError
from hhi_ml.looptrain.aggregate import ROLLOUT_TRIAL_BASE, Aggregate, RolloutSet
from hhi_ml.looptrain.expert import Expert, ExpertOptions, expert_options
from hhi_ml.looptrain.options import KEYS, loop_options
from hhi_ml.looptrain.rollout import MixedFollower, Mixing
from hhi_ml.looptrain.rounds import check_rollout_trials
from hhi_ml.models.windows import Windows
from hhi_ml.robot.backends import RobotState
from hhi_ml.robot.controllers import Gains
from hhi_ml.robot.unicycle import DiffDriveRobot

RATE = 100.0


def straight_track(speed=1.0, seconds=4.0):
    """A leader walking down +x at ``speed``: its place on the path is (speed t, 0)."""
    t = np.arange(int(seconds * RATE)) / RATE
    return {"time": t, "path_x": speed * t, "path_y": np.zeros_like(t), "x": speed * t, "y": np.zeros_like(t)}


@pytest.mark.parametrize("controller", ["kanayama", "fierro_lewis"])
def test_the_experts_label_is_the_controllers_closed_form_at_the_robots_pose(controller):
    track, k = straight_track(), 200  # mid-trial: the smoothed reference is exact, (2 m, 0), heading 0, 1 m/s
    gains = Gains(1.5, 3.0, 0.7)
    expert = Expert(track, ExpertOptions(controller=controller, gains=gains))
    x, y, th = 1.8, 0.1, 0.2  # behind, to the left, turned left
    e1 = math.cos(th) * (2.0 - x) + math.sin(th) * (0.0 - y)
    e2 = -math.sin(th) * (2.0 - x) + math.cos(th) * (0.0 - y)
    e3 = -th
    v = 1.0 * math.cos(e3) + gains.k1 * e1
    w = (1.0 * (gains.k2 * e2 + gains.k3 * math.sin(e3)) if controller == "kanayama"
         else gains.k2 * 1.0 * e2 * math.sin(e3) / e3 + gains.k3 * e3)
    assert expert.label((x, y, th), k) == pytest.approx((v, w), abs=1e-6)


def test_the_experts_label_is_what_the_robots_wheels_can_execute():
    robot = DiffDriveRobot(wheel_speed_max=20.0)  # 0.6 m/s straight at most
    expert = Expert(straight_track(speed=1.0), ExpertOptions(robot=robot))
    v, w = expert.label((1.0, 0.0, 0.0), 200)  # 1 m behind: Kanayama asks 1 + 2·1 = 3 m/s
    assert v == pytest.approx(robot.v_max) and w == pytest.approx(0.0, abs=1e-9)


def test_the_expert_is_the_datasets_own_labeller():
    fallback = {"track": 0.16, "wheel_radius": 0.03, "wheel_speed_max": 100.0, "controller": "kanayama",
                "gains": {"k1": 2, "k2": 2, "k3": 1}, "smoothing_s": 0.15}
    labelled_so = {**fallback, "controller": "fierro_lewis", "gains": {"k1": 1, "k2": 4, "k3": 2}}
    opts = expert_options(labelled_so, fallback)
    assert opts.controller == "fierro_lewis" and opts.gains == Gains(1.0, 4.0, 2.0)
    assert expert_options(None, fallback).controller == "kanayama"
    with pytest.raises(HhiError, match="unknown controller 'pid'"):
        expert_options({**fallback, "controller": "pid"}, fallback)


class Constant:
    """A decoder follower that always asks (v, ω)."""

    ready = True

    def __init__(self, v, w):
        self.twist = (v, w)

    def reset(self):
        pass

    def command(self, wrench, state, k):
        return self.twist


def state(x, y=0.0, th=0.0):
    return RobotState(x, y, th, 0.0, 0.0, 0.0, 0.0)


def test_the_mixed_follower_blends_decoder_and_expert_and_records_the_experts_label():
    track = straight_track()
    expert = Expert(track)
    label = expert.label((1.9, 0.0, 0.0), 200)
    for beta in (0.0, 0.25, 1.0):
        f = MixedFollower(Constant(0.3, -0.5), expert, track, Mixing(beta=beta), np.random.default_rng(0), RATE)
        v, w = f.command(np.arange(6.0), state(1.9), 200)
        assert (v, w) == pytest.approx((beta * label[0] + (1 - beta) * 0.3, beta * label[1] - (1 - beta) * 0.5))
        assert f.labels == [label] and np.array_equal(f.wrench[0], np.arange(6.0))  # the label, whoever drives


def test_the_expert_takes_over_while_the_arm_is_stretched_and_hands_back_below_release():
    track = straight_track()
    expert = Expert(track)
    f = MixedFollower(Constant(0.0, 0.0), expert, track, Mixing(beta=0.0, takeover_m=0.6, release_m=0.3),
                      np.random.default_rng(0), RATE)
    leader = track["x"][200]
    assert f.command(np.zeros(6), state(leader - 0.5), 200) == (0.0, 0.0)  # 0.5 m: the decoder drives
    assert f.command(np.zeros(6), state(leader - 0.7), 200) == pytest.approx(expert.label((leader - 0.7, 0, 0), 200))
    assert f.command(np.zeros(6), state(leader - 0.4), 200) != (0.0, 0.0)  # still the expert (hysteresis)
    assert f.command(np.zeros(6), state(leader - 0.2), 200) == (0.0, 0.0)  # back to the decoder
    assert f.expert_share == [0.0, 1.0, 1.0, 0.0]


def test_the_command_noise_is_low_pass_with_the_asked_sigma():
    track = straight_track(seconds=60.0)
    f = MixedFollower(Constant(0.0, 0.0), Expert(track), track, Mixing(noise_v=0.1, noise_omega=0.4, noise_tau_s=0.5),
                      np.random.default_rng(3), RATE)
    noise = np.array([f.command(np.zeros(6), state(track["x"][k]), k) for k in range(len(track["time"]))])
    assert noise.std(axis=0) == pytest.approx([0.1, 0.4], rel=0.25)
    step = np.corrcoef(noise[:-1, 0], noise[1:, 0])[0, 1]
    assert step == pytest.approx(math.exp(-0.01 / 0.5), abs=0.02)  # an Ornstein–Uhlenbeck step, not white noise


def windows(n, trial, block, value=0.0):
    return Windows(inputs=np.full((n, 3, 6), value, np.float32), targets=np.zeros((n, 2), np.float32),
                   trial=np.full(n, trial), block=np.full(n, block), row=np.arange(n), time=np.arange(n) / RATE)


class Recorded:
    """What Aggregate reads of a recorded DataModule."""

    train, val, test = windows(50, 0, 0), windows(20, 1, 0), windows(30, 2, 0)

    def describe(self):
        return {"samples": 100}


def rollout_frame(n):
    cols = {c: np.random.default_rng(n).normal(size=n) for c in ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz", "v", "omega")}
    return pd.DataFrame({"time": np.arange(n) / RATE, **cols, "window": True})


def test_rollouts_are_trials_of_their_own_in_training_and_validation_never_in_test():
    rollouts = RolloutSet()
    for i, (b, t) in enumerate([(1, 1), (1, 2), (2, 1), (2, 2), (2, 3)]):
        assert rollouts.add(rollout_frame(40 + i), {"round": 1 + i // 3, "block": b, "trial": t, "seed": 9},
                            ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"), ("v", "omega"), 2, 3)
    assert not rollouts.add(rollout_frame(4), {"round": 2, "block": 3, "trial": 1, "seed": 9},
                            ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"), ("v", "omega"), 2, 3)  # shorter than a window
    assert [len(w) for w in rollouts.windows] == [40 + i - 4 for i in range(5)]  # delay 2 + history 3 − 1 dropped
    data = Aggregate(Recorded(), rollouts, val_share=0.4, seed=0)
    ids = set(np.unique(np.concatenate([data.train.trial, data.val.trial])).tolist())
    assert {0, 1} <= ids and {t for t in ids if t >= ROLLOUT_TRIAL_BASE} == set(range(ROLLOUT_TRIAL_BASE,
                                                                                      ROLLOUT_TRIAL_BASE + 5))
    val_rollouts = set(np.unique(data.val.trial[data.val.trial >= ROLLOUT_TRIAL_BASE]).tolist())
    train_rollouts = set(np.unique(data.train.trial[data.train.trial >= ROLLOUT_TRIAL_BASE]).tolist())
    assert len(val_rollouts) == 2 and not val_rollouts & train_rollouts  # whole rollouts, 40 % to validation
    assert data.test is Recorded.test and data.rollout_samples == sum(len(w) for w in rollouts.windows)
    assert len(Aggregate(Recorded(), rollouts, 0.4, 0, keep_recorded=False).train) == len(data.train) - 50
    assert rollouts.rolled_out() == [(1, 1), (1, 2), (2, 1), (2, 2), (2, 3)]


def test_a_rollout_can_keep_every_nth_sample():
    rollouts = RolloutSet()
    rollouts.add(rollout_frame(40), {"round": 1, "block": 1, "trial": 1, "seed": 1}, ("Fx",), ("v",), 0, 1, stride=3)
    (w,) = rollouts.windows
    assert len(w) == 14 and np.array_equal(w.row, np.arange(0, 40, 3))  # rows 0, 3, …, 39 of the rollout
    assert np.array_equal(w.targets[:, 0], rollout_frame(40)["v"].to_numpy(np.float32)[::3])


def test_a_held_out_trial_rolled_out_is_refused():
    rollouts = RolloutSet()
    rollouts.add(rollout_frame(40), {"round": 1, "block": 2, "trial": 3, "seed": 1}, ("Fx",), ("v",), 0, 1)
    check_rollout_trials(rollouts, [(1, 4)])
    with pytest.raises(HhiError, match=r"held-out trials \[\(2, 3\)\] were rolled out"):
        check_rollout_trials(rollouts, [(2, 3), (1, 4)])


@pytest.mark.parametrize("section, message", [
    ({"rounds": -1}, "loop.rounds=-1: expected a whole number ≥ 0"),
    ({"rounds": 1.5}, "loop.rounds=1.5: expected a whole number"),
    ({"beta": 2}, "loop.beta=2.0: expected a share between 0 and 1"),
    ({"beta": "lots"}, "loop.beta='lots': expected a number"),
    ({"warm_start": "yes"}, "loop.warm_start='yes': expected true or false"),
    ({"takeover_m": 0.3, "release_m": 0.5}, "loop.release_m=0.5: expected a stretch ≥ 0 m below takeover_m=0.3"),
    ({"bogus": 1}, "loop.bogus: unknown key"),
])
def test_a_bad_loop_key_is_one_line_naming_it(section, message):
    with pytest.raises(HhiError) as err:
        loop_options({**_defaults(), **section})
    assert message in str(err.value) and "\n" not in str(err.value)


def _defaults() -> dict:
    """The loop section as conf/loop_train.yaml gives it: the one place of its defaults."""
    from hhi_ml.config import compose, to_primitive

    return to_primitive(compose("loop_train").loop)


def test_every_loop_key_comes_from_the_yaml_and_a_missing_one_is_named():
    assert set(_defaults()) == set(KEYS)
    loop_options(_defaults())
    with pytest.raises(HhiError, match=r"^loop.beta: missing"):
        loop_options({k: v for k, v in _defaults().items() if k != "beta"})


def test_the_mixing_schedule_decays_over_rounds():
    opts = loop_options({**_defaults(), "beta": 0.8, "beta_decay": 0.5, "noise_v": 0.1, "noise_decay": 0.5})
    assert [opts.mixing(r).beta for r in (1, 2, 3)] == pytest.approx([0.8, 0.4, 0.2])
    assert [opts.mixing(r).noise_v for r in (1, 2, 3)] == pytest.approx([0.1, 0.05, 0.025])
    seeds = {opts.leader_seed(r, 0) for r in (1, 2, 3)}
    assert len(seeds) == 3 and 0 not in seeds  # fresh leaders each round, never the playback's seed
