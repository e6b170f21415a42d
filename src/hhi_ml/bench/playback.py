"""``make bench ARGS=playback``.

Playback of one ~10 s trial (open loop: ≤ 0.2 s kinematic, ≤ 2 s MuJoCo) and the closed loop
at 100 Hz (faster than real time on both backends), with P01's mlp decoder."""

from __future__ import annotations

import time

from hhi_ml.bench.common import default_dataset, train_p01


def run() -> None:
    import numpy as np
    import torch

    from hhi_ml.dataset.io import read_manifest, read_participant
    from hhi_ml.playback.closed_loop import run_follower
    from hhi_ml.playback.followers import DecoderFollower
    from hhi_ml.playback.open_loop import play_trial
    from hhi_ml.playback.session import Setup
    from hhi_ml.sim.guided import Arm, Handle, leader_spec, leader_tracks

    directory = default_dataset()
    manifest = read_manifest(directory)
    frame = read_participant(directory, "P01", labelled=True, manifest=manifest)
    decoder = train_p01("mlp", "data.window=false").decoder
    torch.set_num_threads(1)  # after training (which sets its own): one sample at a time, as hhi-ml playback runs
    rate = manifest.sample_rate_hz
    lengths = frame.groupby(["block", "trial"], sort=False).size()
    key = (lengths - 10 * rate).abs().idxmin()  # the trial closest to 10 s
    trial = frame[(frame["block"] == key[0]) & (frame["trial"] == key[1])].reset_index(drop=True)
    seconds = len(trial) / rate
    truth = manifest.participants["P01"]["truth"]
    meta = next(t for t in truth["trials"] if (t["block"], t["trial"]) == tuple(key))
    started = time.perf_counter()
    track = leader_tracks([leader_spec(meta["path"], meta["cruise_speed"], 0, *key)], rate)[0]
    world = time.perf_counter() - started
    arm = Arm.from_truth(truth)
    arm = Arm(**{**arm.__dict__, "reach": float("inf")})  # time the whole trial, even if the decoder loses the leader
    decoder.predict_frame(trial.head(100), learning_window=False)  # first-use work (tracing) is not playback
    warm = decoder.stream()
    for sample in trial[list(decoder.inputs)].to_numpy()[:100]:
        warm.push(sample)
    for backend in ("kinematic", "mujoco"):
        setup = Setup(rate_hz=rate, backend=backend)
        robot, shaper = setup.make_backend(), setup.shaper()
        started = time.perf_counter()
        pred = decoder.predict_frame(trial, learning_window=False)
        measures, _, _ = play_trial(trial, pred["v_pred"], pred["omega_pred"], robot, shaper, rate)
        open_s = time.perf_counter() - started
        handle = Handle(arm, truth, setup.sensor, np.random.default_rng(0), 1 / rate)
        started = time.perf_counter()
        run = run_follower(track, handle, DecoderFollower(decoder), robot, shaper, rate)
        closed_s = time.perf_counter() - started
        simulated = len(run["x"]) / rate
        target = 0.2 if backend == "kinematic" else 2.0
        print(f"playback {backend:<9}: open loop of a {seconds:.1f} s trial {open_s:.3f} s (target ≤ {target} s; "
              f"curvature r {measures['curvature_corr']:.2f}); closed loop {simulated:.1f} s at {rate:g} Hz in "
              f"{closed_s:.2f} s = {simulated / closed_s:.1f}× real time (target > 1×)")
    print(f"playback world: the leader's {track['time'][-1]:.1f} s walk precomputed at the integration step in {world:.2f} s")
