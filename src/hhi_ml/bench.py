"""``make bench``: measured speed figures, printed (never asserted by unit tests).

``python -m hhi_ml.bench [name …]`` runs the named benchmarks (all by default).
"""

from __future__ import annotations

import functools
import sys
import tempfile
import time
from pathlib import Path

BENCHMARKS = {}


def benchmark(fn):
    BENCHMARKS[fn.__name__.removeprefix("bench_")] = fn
    return fn


@benchmark
def bench_cohort():
    """Simulate and label the default cohort (6 × 6 × 4); target < 60 s on 2 cores."""
    from hhi_ml.commands.label import labelling_options
    from hhi_ml.config import compose
    from hhi_ml.dataset.io import write_dataset
    from hhi_ml.robot.labelling import label_frame
    from hhi_ml.sim.cohort import simulate_cohort

    cfg = compose("label")
    started = time.perf_counter()
    manifest, frames = simulate_cohort(participants=6, blocks=6, seed=0)
    simulated = time.perf_counter()
    options = labelling_options(cfg.robot)
    labelled = {pid: label_frame(frame, **options)[0] for pid, frame in frames.items()}
    done = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        write_dataset(Path(tmp) / "ds", manifest, frames)
    written = time.perf_counter()
    samples = sum(len(f) for f in labelled.values())
    print(f"cohort: {samples} samples; simulate {simulated - started:.2f} s, label {done - simulated:.2f} s, "
          f"write {written - done:.2f} s; simulate+label {done - started:.2f} s (target < 60 s)")


@benchmark
def bench_dead_time():
    """Q2's dead-time estimator (study/dead_time.py) against the truth on the default cohort with
    the follower's body tracked: per participant, median abs error, Spearman; targets ≤ 15 ms, ≥ 0.9."""
    import numpy as np

    from hhi_ml.sim.cohort import simulate_cohort
    from hhi_ml.study.dead_time import participant_dead_time
    from hhi_ml.study.q2_dead_time import agreement

    manifest, frames = simulate_cohort(participants=6, blocks=6, seed=0, follower_tracking=True)
    rate = manifest.sample_rate_hz
    for source in ("follower_body", "handle"):
        truth, estimates, seconds = [], [], []
        for pid, frame in frames.items():
            started = time.perf_counter()
            est = participant_dead_time(frame, rate, source)
            seconds.append(time.perf_counter() - started)
            truth.append(manifest.participants[pid]["truth"]["delay_ms"])
            estimates.append(est["dead_time_ms"])
            lo, hi = est["interval"]
            print(f"dead time ({source}) {pid}: true {truth[-1]:.0f} ms, estimate {est['dead_time_ms']:.1f} ms "
                  f"[{lo:.1f}, {hi:.1f}] ({est['n_trials']} trials, {seconds[-1]:.2f} s)")
        a = agreement(truth, estimates)
        rho = "n/a" if a["spearman"] is None else f"{a['spearman']:.3f}"
        print(f"dead time ({source}): median abs error {a['median_abs_error_ms']:.1f} ms, Spearman {rho} "
              f"(n = {a['n']}; targets ≤ 15 ms, ≥ 0.9 from the follower's body); "
              f"{np.median(seconds):.2f} s per participant")


@functools.lru_cache(maxsize=1)
def _default_dataset() -> Path:
    """The default cohort, labelled: data/sim if `make run` made it, else a fresh copy (once per process)."""
    from hhi_ml.config import compose
    from hhi_ml.dataset.io import read_manifest

    cfg = compose("train")
    directory = Path(cfg.dataset.dir)
    try:
        if read_manifest(directory).labelled:
            return directory
    except Exception:
        pass
    from hhi_ml.commands import label, simulate

    tmp = Path(tempfile.mkdtemp(prefix="hhi-bench-")) / "sim"
    simulate.run(compose("simulate", [f"dataset.dir={tmp}"]))
    label.run(compose("label", [f"dataset.dir={tmp}"]))
    return tmp


def _train(model: str, *overrides: str):
    from hhi_ml.config import compose
    from hhi_ml.training import train_decoder

    cfg = compose("train", [f"dataset.dir={_default_dataset()}", "data.participant=P01", f"model={model}",
                            "trainer.threads=2", *overrides])
    return train_decoder(cfg, track=False)


def _single_sample_ms(decoder, windows, repeats: int = 2000) -> float:
    import numpy as np

    x = windows[:1]
    for _ in range(50):
        decoder.predict(x)
    times = []
    for i in range(repeats):
        x = windows[i % len(windows)][None]
        t = time.perf_counter()
        decoder.predict(x)
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1000)


def _stream_push_ms(decoder, frame, repeats: int = 2000) -> float:
    """Median time of one ``stream().push`` (a full window buffered) over a recorded wrench stream."""
    import numpy as np

    samples = frame[list(decoder.inputs)].to_numpy()
    stream = decoder.stream()
    for sample in samples[:decoder.delay + decoder.history + 50]:  # fill the window, warm up
        stream.push(sample)
    times = []
    for i in range(repeats):
        sample = samples[i % len(samples)]
        t = time.perf_counter()
        stream.push(sample)
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1000)


def _naive_epoch_seconds(x, y, epochs: int = 5) -> tuple[float, float]:
    """Per-epoch cost of the study's loop (batch 32) as a plain PyTorch loop and through a naive
    Lightning DataLoader (TensorDataset, automatic optimisation) — the baselines."""
    import lightning as L
    import torch
    from torch.utils.data import DataLoader, TensorDataset

    from hhi_ml.models.networks import MLP

    torch.manual_seed(0)
    net = MLP(x.shape[2], x.shape[1], y.shape[1])
    opt = torch.optim.RMSprop(net.parameters(), lr=1e-3)
    started = time.perf_counter()
    for _ in range(epochs):
        order = torch.randperm(len(x))
        for i in range(0, len(x), 32):
            idx = order[i:i + 32]
            loss = torch.nn.functional.mse_loss(net(x[idx]), y[idx])
            opt.zero_grad()
            loss.backward()
            opt.step()
    plain = (time.perf_counter() - started) / epochs

    class Naive(L.LightningModule):
        def __init__(self):
            super().__init__()
            self.net = MLP(x.shape[2], x.shape[1], y.shape[1])

        def training_step(self, batch, _):
            loss = torch.nn.functional.mse_loss(self.net(batch[0]), batch[1])
            self.log("train_loss", loss)
            return loss

        def configure_optimizers(self):
            return torch.optim.RMSprop(self.parameters(), lr=1e-3)

    loader = DataLoader(TensorDataset(x, y), batch_size=32, shuffle=True)
    trainer = L.Trainer(max_epochs=epochs, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu")
    started = time.perf_counter()
    trainer.fit(Naive(), loader)
    return plain, (time.perf_counter() - started) / epochs


@benchmark
def bench_decoders():
    """Training time and test R² of every neural decoder on P01; single-sample inference and stream push."""
    import torch

    targets = {"thesis_mlp": 30.0, "mlp": 10.0, "lagged_mlp": 60.0, "tcn": 60.0, "gru": 60.0}
    for model, target in targets.items():
        result = _train(model)
        r2 = "  ".join(f"R² {o} {result.metrics[f'test_r2_{o}']:.3f}" for o in result.decoder.outputs)
        torch.set_num_threads(1)
        infer = _single_sample_ms(result.decoder, result.datamodule.test.inputs)
        push = _stream_push_ms(result.decoder, result.datamodule.frame)
        print(f"{model:<11} fit {result.info['fit_seconds']:6.1f} s (target ≤ {target:.0f} s), "
              f"{len(result.decoder.curves.val)} epochs ({result.decoder.curves.steps} steps), "
              f"{result.info.get('n_train', len(result.datamodule.train))} training samples, {r2}; single-sample "
              f"inference median {infer:.3f} ms, stream push median {push:.3f} ms (targets ≤ 0.2 ms)")


@benchmark
def bench_thesis_full():
    """The study's full 3200-epoch budget against early stopping, the naive baselines, and the study's exact
    protocol for Q0 (6 × thesis_mlp, random split, batch 32, no early stopping) batched as the study trains it,
    beside P01's decoder alone. ``HHI_ML_BENCH_THESIS_EPOCHS`` shortens the budget (e.g. 320) to re-measure fast."""
    import os

    import torch

    from hhi_ml.batched import measure
    from hhi_ml.cli import startup
    from hhi_ml.dataset.io import read_manifest

    startup()
    epochs = int(os.environ.get("HHI_ML_BENCH_THESIS_EPOCHS", 3200))
    early = _train("thesis_mlp")
    dm = early.datamodule
    x, y = (torch.from_numpy(a) for a in early.decoder.scaled(dm.train))
    plain, naive = _naive_epoch_seconds(x, y)
    print(f"baselines per epoch ({len(x)} samples, batch 32): plain PyTorch loop {plain:.3f} s, naive Lightning "
          f"DataLoader {naive:.3f} s → 3200 epochs ≈ {plain * 3200:.0f} s and ≈ {naive * 3200:.0f} s (extrapolated)")
    full = _train("thesis_mlp", "model.patience=null", "model.restore_best=false", f"model.max_epochs={epochs}")
    for o in early.decoder.outputs:
        a, b = early.metrics[f"test_r2_{o}"], full.metrics[f"test_r2_{o}"]
        print(f"thesis_mlp R² {o}: early-stopped {a:.3f} in {early.info['fit_seconds']:.1f} s "
              f"({len(early.decoder.curves.val)} epochs) vs the study's full {epochs} epochs (last weights) {b:.3f} in "
              f"{full.info['fit_seconds']:.0f} s (difference {a - b:+.3f}; target: within 0.02 or better)")
    # The study's exact protocol for Q0: every participant's decoder on the random split, batched, beside P01 alone
    participants = sorted(read_manifest(_default_dataset()).participants)
    protocol = ("data.split.kind=thesis", "model.patience=null", "model.restore_best=false", f"model.max_epochs={epochs}")
    alone = _train("thesis_mlp", *protocol, "trainer.threads=1")  # one thread, as each of a study's workers
    q0 = measure.thesis_q0(_default_dataset(), epochs, 2, participants)
    one = alone.info["fit_seconds"]
    print(f"thesis protocol, Q0 ({len(participants)} × thesis_mlp, {epochs} epochs of batch 32, random split, no early "
          f"stopping), {measure.load_note()}: batched {q0['seconds'] / 60:.1f} min in all, tracked, on 2 processes "
          f"(batches of {q0['batches']}; target ≤ 10 min) vs one at a time ≈ {len(participants) * one / 60:.0f} min "
          f"({one:.0f} s for P01 alone, measured here; ≈ {len(participants) * one / 120:.0f} min on 2 processes)")
    row = next(r for r in q0["rows"] if r["participant"] == participants[0])
    for o in alone.decoder.outputs:
        a, b = row[f"test_r2_{o}"], alone.metrics[f"test_r2_{o}"]
        print(f"  {participants[0]} test R² {o}: batched {a:.3f} vs alone {b:.3f} (difference {a - b:+.4f}; "
              f"target within ±0.02)")


@benchmark
def bench_study():
    """The default study (mlp, all questions) batched beside unbatched (``study.batched=false``), each on fresh
    stores in this run: the quick profile (``make run``'s; target ≤ 90 s) and the full one (648 decoders; target
    ≤ 5 min), every decoder's test R² matched by job key (target: within ±0.02), and the bookkeeping per
    decoder. ``HHI_ML_BENCH_STUDY=quick`` (or ``full``) runs one profile; ``HHI_ML_BENCH_UNBATCHED=0`` skips
    the unbatched runs (the slow half)."""
    import os

    from hhi_ml.batched import measure
    from hhi_ml.cli import startup

    startup()  # the study verb's quiet MLflow and Lightning
    dataset = _default_dataset()
    profiles = [p for p in os.environ.get("HHI_ML_BENCH_STUDY", "quick,full").split(",") if p]
    unbatched = os.environ.get("HHI_ML_BENCH_UNBATCHED", "1") != "0"
    targets = {"quick": 90, "full": 300}
    book = measure.bookkeeping(dataset)
    print(f"bookkeeping per decoder (CPU s, a batch of 12 Q2 jobs, {measure.load_note()}): training "
          f"{book['fit']:.2f} s; results and MLflow writes {book['no_figures'] - book['untracked']:.2f} s, with the "
          f"grid's two figures {book['figures'] - book['untracked']:.2f} s")
    for profile in profiles:
        b = measure.study_run(dataset, profile, True)
        line = (f"study ({profile} profile, mlp, {len(b['results']['_meta']['participants'])} participants), "
                f"{measure.load_note()}: batched {b['seconds']:.0f} s = {b['seconds'] / 60:.1f} min (CPU {b['cpu']:.0f} s), "
                f"{b['trained']} decoders trained (target ≤ {targets.get(profile, 0)} s)")
        if unbatched:
            u = measure.study_run(dataset, profile, False)
            same = measure.compare(measure.child_scores(b["uri"], b["study"]), measure.child_scores(u["uri"], u["study"]))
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


@benchmark
def bench_playback():
    """Playback of one ~10 s trial (open loop: ≤ 0.2 s kinematic, ≤ 2 s MuJoCo) and the closed loop
    at 100 Hz (faster than real time on both backends), with P01's mlp decoder."""
    import numpy as np
    import torch

    from hhi_ml.dataset.io import read_manifest, read_participant
    from hhi_ml.playback.closed_loop import run_follower
    from hhi_ml.playback.followers import DecoderFollower
    from hhi_ml.playback.open_loop import play_trial
    from hhi_ml.playback.session import Setup
    from hhi_ml.sim.guided import Arm, Handle, leader_spec, leader_tracks

    directory = _default_dataset()
    manifest = read_manifest(directory)
    frame = read_participant(directory, "P01", labelled=True, manifest=manifest)
    decoder = _train("mlp", "data.window=false").decoder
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


@benchmark
def bench_loop_train():
    """``hhi-ml loop-train`` of P01 (gru, the default rounds, kinematic) on the default cohort, beside one
    ordinary ``hhi-ml train`` of the same model, participant and data keys; target ≤ 5 min on 2 cores."""
    import json

    from hhi_ml.cli import startup
    from hhi_ml.commands import loop_train, train
    from hhi_ml.config import compose

    startup()  # the command line's quiet MLflow and Lightning: the figures, not their banners
    directory = _default_dataset()
    with tempfile.TemporaryDirectory() as tmp:
        store = [f"tracking.uri=sqlite:///{tmp}/mlflow.db", f"tracking.artifacts={tmp}/artifacts"]
        common = [f"dataset.dir={directory}", "data.participant=P01", "model=gru", *store]
        looped = compose("loop_train", [*common, "backend=kinematic", f"out={tmp}/loop"])
        window = f"data.window={str(bool(looped.data.window)).lower()}"  # the loop's data keys, for a like comparison
        started = time.perf_counter()
        train.run(compose("train", [*common, window]))
        train_s = time.perf_counter() - started
        started = time.perf_counter()
        loop_train.run(looped)
        loop_s = time.perf_counter() - started
        result = json.loads((Path(tmp) / "loop" / "loop_train.json").read_text())
    for row in result["rounds"]:
        print(f"loop_train round {row['round']}: {row['samples']} samples, held-out R² v {row['r2_v']:.3f} "
              f"ω {row['r2_omega']:.3f}; closed loop completed {row['completed_fraction']:.2f}, rms force "
              f"{row['rms_force_n']:.1f} N, lag {_fmt(row['lag_ms'], '.0f')} ms, curvature r "
              f"{_fmt(row['curvature_corr'], '.2f')}")
    refs = result["references"]
    print("loop_train references: " + "; ".join(
        f"{k} completed {v['completed_fraction']:.2f}, rms force {v['rms_force_n']:.1f} N" for k, v in refs.items()))
    print(f"loop_train: P01 gru, {len(result['rounds']) - 1} rounds, kinematic: {loop_s:.0f} s (target ≤ 300 s); one "
          f"hhi-ml train of the same ({window}): {train_s:.0f} s")


def _fmt(value, spec: str) -> str:
    return "n/a" if value is None else format(value, spec)


CASES = ("own leader", "new leader", "unseen paths")


@benchmark
def bench_loop_targets():
    """Issue 20's targets on held-out trials of a cohort of another seed: per backend, model and participant,
    ``hhi-ml loop-train`` (its round 0 is the behaviour-cloned decoder), then ``hhi-ml playback … trials=test``
    of both decoders behind their own leader, the next participant's (``closed_loop.new_leader``) and on the
    same participants' walks of unseen paths (a 120° hook, a U-turn), beside the admittance and the simulated
    human; a table per backend and a verdict per target. Options by environment: ``HHI_ML_BENCH_TARGETS_SEED``
    (5), ``_PARTICIPANTS`` (all of the cohort), ``_BACKENDS`` (kinematic,mujoco), ``_MODELS`` (gru; causal too),
    ``_DIR`` (a bench directory to keep, and to resume in: datasets and finished loop-trains are reused)."""
    import os

    from hhi_ml.cli import startup
    from hhi_ml.config import compose, override, to_primitive
    from hhi_ml.dataset.io import read_manifest

    def option(key, default):
        return [v for v in os.environ.get(f"HHI_ML_BENCH_TARGETS_{key}", default).split(",") if v]

    startup()
    started = time.perf_counter()
    seed = int(option("SEED", "5")[0])
    root = Path(os.environ.get("HHI_ML_BENCH_TARGETS_DIR") or tempfile.mkdtemp(prefix="hhi-bench-targets-"))
    # the paths no decoder trained on: the study's Q3's (conf/profile/quick.yaml: a 120° hook, a U-turn)
    unseen = override("cohort.paths", to_primitive(compose("study").study.q3.unseen_paths))
    datasets = {"own": _labelled_cohort(root / f"seed{seed}", seed),
                "unseen": _labelled_cohort(root / f"seed{seed}-unseen", seed, unseen)}
    cohort = sorted(read_manifest(datasets["own"]).participants)
    participants = option("PARTICIPANTS", ",".join(cohort))
    print(f"loop_targets: cohort seed {seed} ({len(cohort)} participants) in {root}; datasets ready after "
          f"{time.perf_counter() - started:.0f} s")
    verdicts: dict = {}
    for backend in option("BACKENDS", "kinematic,mujoco"):
        rows = []
        for model in option("MODELS", "gru"):
            for p in participants:
                leader = cohort[(cohort.index(p) + 1) % len(cohort)]  # the next participant's leader
                first = p not in {r["participant"] for r in rows}  # the references once per participant
                rows += _loop_and_play(root, datasets, p, leader, model, backend, references=first)
        for target, status in _print_targets(backend, rows).items():
            verdicts.setdefault(target, {})[backend] = status
    for target, by in verdicts.items():  # "on both robots": every backend run must pass
        status = "FAIL" if "FAIL" in by.values() else " / ".join(dict.fromkeys(by.values()))
        print(f"target {target} on {' and '.join(by)}: {status}")
    print(f"loop_targets: wall time {time.perf_counter() - started:.0f} s on {os.cpu_count()} cores "
          f"(load {os.getloadavg()[0]:.1f})")


def _labelled_cohort(directory: Path, seed: int, *overrides: str) -> Path:
    """A simulated cohort, labelled, in ``directory`` (reused if it is already there and labelled)."""
    from hhi_ml.commands import label, simulate
    from hhi_ml.config import compose
    from hhi_ml.dataset.io import read_manifest

    if not ((directory / "dataset.json").is_file() and read_manifest(directory).labelled):
        simulate.run(compose("simulate", [f"dataset.dir={directory}", f"seed={seed}", *overrides]))
        label.run(compose("label", [f"dataset.dir={directory}"]))
    return directory


def _loop_and_play(root: Path, datasets: dict, participant: str, leader: str, model: str, backend: str,
                   references: bool) -> list[dict]:
    """One participant's rows: the behaviour-cloned (round 0) and loop-trained decoders in every case, and the
    admittance and human references in the same loops (behind the new leader too)."""
    import json

    from hhi_ml.commands import loop_train, playback
    from hhi_ml.config import compose

    store = [f"tracking.uri=sqlite:///{root}/mlflow.db", f"tracking.artifacts={root}/artifacts"]
    common = [f"data.participant={participant}", f"backend={backend}", *store]
    out = root / "loop" / f"{participant}-{model}-{backend}"
    started = time.perf_counter()
    if not (out / "loop_train.json").is_file():  # a resumed bench keeps the loop-trains it finished
        loop_train.run(compose("loop_train", [f"dataset.dir={datasets['own']}", f"model={model}", *common, f"out={out}"]))
    loop = json.loads((out / "loop_train.json").read_text())
    trained_s = time.perf_counter() - started
    rows = []
    for follower, r in (("bc", loop["rounds"][0]), ("loop", loop["rounds"][-1])):
        # the references once (the same loop for both decoders); the human always: curvature r is measured against it
        refs = references and follower == "loop"
        offline = {"r2_v": r["r2_v"], "r2_omega": r["r2_omega"]}
        for name, extra in (("own", [f"closed_loop.new_leader=[{leader}]"]), ("unseen", [])):
            o = root / "play" / f"{participant}-{model}-{backend}-{follower}-{name}"
            playback.run(compose("playback", [
                f"model_uri=runs:/{r['run_id']}/decoder", f"dataset.dir={datasets[name]}", *common,
                "mode=closed_loop", "trials=test", "seed=0", "figures=0", f"out={o}", *extra,
                f"closed_loop.references={'[human, admittance]' if refs else '[human]'}"]))
            result = json.loads((o / "playback.json").read_text())
            case = "own leader" if name == "own" else "unseen paths"
            rows.append({**result["summary"], **offline, "participant": participant, "follower": f"{model} {follower}",
                         "case": case})
            for ref, summary in (result["summary"]["references"].items() if refs else ()):
                rows.append({**summary, "participant": participant, "follower": ref, "case": case})
            if name == "own":
                behind = result["cases"]["new_leader"][leader]["summary"]
                case = f"new leader ({leader})"
                rows.append({**behind, **offline, "participant": participant, "follower": f"{model} {follower}",
                             "case": case})
                for ref, summary in (behind["references"].items() if refs else ()):
                    rows.append({**summary, "participant": participant, "follower": ref, "case": case})
    print(f"loop_targets {participant} {model} {backend}: loop-train {loop.get('seconds', trained_s):.0f} s "
          f"({len(loop['rounds']) - 1} rounds), playbacks {time.perf_counter() - started - trained_s:.0f} s")
    return rows


def _print_targets(backend: str, rows: list[dict]) -> dict:
    """The table of one backend (markdown) and issue 20's verdicts for its loop-trained decoders
    ({target: PASS | FAIL | not measured})."""
    print(f"\nloop_targets, {backend}: held-out trials (trials=test), medians over trials; R² offline on the "
          f"held-out recorded trials\n")
    print("| participant | follower | case | completed | RMS force N | lag ms | curvature r | R² v | R² ω |")
    print("|---|---|---|---|---|---|---|---|---|")
    order = list(dict.fromkeys(r["participant"] for r in rows))
    rank = {"bc": 0, "loop": 1, "admittance": 2, "human": 3}  # "gru bc", "gru loop", then the references

    def place(r):
        case = next(i for i, c in enumerate(CASES) if r["case"].startswith(c))
        return order.index(r["participant"]), case, rank[r["follower"].split()[-1]], r["follower"]

    rows = sorted(rows, key=place)
    for r in rows:
        done = f"{r.get('completed', 0)}/{r['trials']} ({_fmt(r.get('completed_fraction'), '.2f')})"
        print(f"| {r['participant']} | {r['follower']} | {r['case']} | {done} | {_fmt(r.get('rms_force_n'), '.1f')} | "
              f"{_fmt(r.get('lag_ms'), '.0f')} | {_fmt(r.get('curvature_corr'), '.2f')} | "
              f"{_fmt(r.get('r2_v'), '.3f')} | {_fmt(r.get('r2_omega'), '.3f')} |")
    ref = {(r["participant"], r["case"], r["follower"]): r for r in rows}
    looped = [r for r in rows if r["follower"].endswith(" loop")]

    statuses = {}

    def verdict(target, checks):  # checks: (where, shown value, met? — None: not measured there)
        missed = [f"{w} {v}" for w, v, ok in checks if ok is False]
        unmeasured = [w for w, _, ok in checks if ok is None]
        if missed:
            status = "FAIL"
        elif len(unmeasured) == len(checks):
            status = "not measured"
        else:
            status = "PASS where measured" if unmeasured else "PASS"
        statuses[target] = status
        notes = ([f"missed: {'; '.join(missed)}"] if missed else []) + ([f"not measured: {'; '.join(unmeasured)}"]
                                                                      if unmeasured else [])
        print(f"target {target} ({backend}): {status}" + (f" ({' | '.join(notes)})" if notes else ""))

    def met(value, test):
        return None if value is None else bool(test(value))

    def where(r):
        return f"{r['participant']} {r['follower']} {r['case']}"

    print()
    for case, floor in (("own leader", 0.95), ("new leader", 0.90), ("unseen paths", 0.90)):
        verdict(f"{case} completed ≥ {floor:.0%}",
                [(where(r), _fmt(r.get("completed_fraction"), ".2f"), met(r.get("completed_fraction"), lambda v: v >= floor))
                 for r in looped if r["case"].startswith(case)])
    force = []
    for r in looped:
        human = ref.get((r["participant"], r["case"], "human"), {}).get("rms_force_n")
        adm = ref.get((r["participant"], r["case"], "admittance"), {}).get("rms_force_n")
        f = r.get("rms_force_n")
        ok = None if None in (f, human, adm) else f <= 1.25 * human and f < adm
        force.append((where(r), f"{_fmt(f, '.1f')} N vs human {_fmt(human, '.1f')}, admittance {_fmt(adm, '.1f')}", ok))
    verdict("median RMS force ≤ 1.25 × human's and < admittance's (every case)", force)
    verdict("lag ≤ 300 ms (every case)",
            [(where(r), _fmt(r.get("lag_ms"), ".0f"), met(r.get("lag_ms"), lambda v: v <= 300)) for r in looped])
    verdict("curvature r ≥ 0.8 (every case)",
            [(where(r), _fmt(r.get("curvature_corr"), ".2f"), met(r.get("curvature_corr"), lambda v: v >= 0.8))
             for r in looped])
    return statuses


def _missed_in_stalls(record_dir, probes: list[dict]) -> dict:
    """A session's missed deadlines, and how many of them fell in a stall of one of the machine's CPUs
    (the stall probes', live/stall_probe.py). A missed command's interval runs from the newest sample
    before it (the loop was waiting since) to when it went out."""
    import pandas as pd

    from hhi_ml.live.stall_probe import overlapping

    stalls = [s for p in probes for s in p["stalls"]]
    found = list(Path(record_dir).glob("**/commands.parquet")) if Path(record_dir).is_dir() else []
    intervals = []
    if found:
        c = pd.read_parquet(found[0], columns=["t", "t_recv", "latency_ms", "missed"])
        since = c["t_recv"].ffill()  # a timer command has no sample: the last one received before it
        late = c[c["missed"]]
        intervals = list(zip(since[late.index].fillna(late["t"] - late["latency_ms"] / 1000), late["t"]))
    return {"count": len(stalls), "cpus": len(probes), "longest_ms": max((b - a for a, b in stalls), default=0.0) * 1000,
            "per_cpu": [len(p["stalls"]) for p in probes], "missed": len(intervals),
            "missed_in_stalls": overlapping(intervals, stalls)}


def _stalls_text(h: dict) -> str:
    return (f"the machine's CPUs stalled {h['count']} times over 5 ms ({'/'.join(map(str, h['per_cpu']))} on its "
            f"{h['cpus']} CPUs; longest {h['longest_ms']:.1f} ms; a bare real-time sleeper pinned to each); "
            f"{h['missed_in_stalls']} of the {h['missed']} missed deadlines fell in one")


@benchmark
def bench_serve():
    """``serve`` on an RDT emulator (its own process) on 127.0.0.1 at 100 Hz and 1 kHz, mlp and tcn
    decoders, recording on: receive → command-out latency, lost samples, missed deadlines (a command
    later than one decoder period after its sample), CPU of the serving process; then a participant
    switch under load. Targets on 2 cores: p99 ≤ 2 ms at 1 kHz, none lost at 100 Hz, no missed
    deadlines. ``HHI_ML_BENCH_SERVE_S`` shortens the 60 s runs. Last line: JSON by input rate."""
    import json
    import os
    import socket
    import subprocess

    from hhi_ml.config import compose, to_primitive
    from hhi_ml.live.factory import serve
    from hhi_ml.live import stall_probe
    from hhi_ml.live.control import send
    from hhi_ml.tracking.models import load_decoder

    seconds = float(os.environ.get("HHI_ML_BENCH_SERVE_S", 60))
    tmp = Path(tempfile.mkdtemp(prefix="hhi-bench-serve-"))
    dataset = _default_dataset()
    decoders = {m: str(_train(m).decoder.save(tmp / m)) for m in ("mlp", "tcn")}
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # the robot's port: bound, never read
    sink.bind(("127.0.0.1", 0))

    def case(model, rate, duration, during=None, extra=()):
        emulator = subprocess.Popen([sys.executable, "-m", "hhi_ml.live.emulator", "--dataset", str(dataset),
                                     "--rate", str(rate), "--port", "0"], stdout=subprocess.PIPE, text=True)
        # the machine's own stalls over the same seconds: a bare real-time sleeper pinned to each CPU
        probes = stall_probe.start_all(duration + 2)
        try:
            port = emulator.stdout.readline().split()[0].rsplit(":", 1)[1]  # rdt=127.0.0.1:PORT …
            cfg = to_primitive(compose("serve", [
                f"model_uri={decoders[model]}", "source=netft", f"source.address=127.0.0.1:{port}",
                f"source.rate_hz={rate}", f"sink.address=127.0.0.1:{sink.getsockname()[1]}",
                "control.address=127.0.0.1:0", f"duration_s={duration}", "status=false",
                f"record.dir={tmp}/{model}-{rate}-{time.monotonic_ns()}", *extra]))
            box = {}
            if during:
                import threading

                def on_ready(server):
                    box["thread"] = threading.Thread(target=during, args=(server,), daemon=True)
                    box["thread"].start()
            else:
                on_ready = None
            summary = serve(cfg, load_decoder, on_ready=on_ready)
            if "thread" in box:
                box["thread"].join(5)
            host = stall_probe.collect(probes, timeout_s=duration + 30)
            summary["host_stalls"] = _missed_in_stalls(cfg["record"]["dir"], host)
            return summary
        finally:
            emulator.terminate()
            emulator.wait(10)
            for probe in probes:
                if probe.poll() is None:
                    probe.kill()
                    probe.wait(10)

    results = {}
    for rate in (100, 1000):
        for model in ("mlp", "tcn"):
            s = case(model, rate, seconds)
            results.setdefault(str(rate), {})[model] = s
            print(f"serve {model} at {rate} Hz input, {s['duration_s']:.0f} s: {s['commands']} commands "
                  f"({s['skipped']} superseded in bursts), latency median {s['p50_ms']:.3f} ms, p99 {s['p99_ms']:.3f} ms, "
                  f"max {s['max_ms']:.1f} ms (the loop's own work: median {s['compute_p50_ms']:.3f}, p99 "
                  f"{s['compute_p99_ms']:.3f} ms); lost {s['lost']}, missed deadlines {s['missed_deadlines']}, "
                  f"CPU {s['cpu_percent']:.0f} % of a core, {s['scheduling']}, load {os.getloadavg()[0]:.1f} "
                  f"(targets: p99 ≤ 2 ms at 1 kHz, 0 lost at 100 Hz, 0 missed); {_stalls_text(s['host_stalls'])}")
    n = case("mlp", 1000, min(20.0, seconds), extra=["realtime.priority=null"])
    print(f"serve mlp at 1000 Hz at normal priority (for comparison, not a target): p99 {n['p99_ms']:.3f} ms, "
          f"loop's own work p99 {n['compute_p99_ms']:.3f} ms, missed deadlines {n['missed_deadlines']}, "
          f"load {os.getloadavg()[0]:.1f}")

    def switch(server):
        time.sleep(min(5.0, seconds / 3))
        send(("127.0.0.1", server.control.address[1]), {"cmd": "switch", "model": decoders["tcn"]})

    s = case("mlp", 100, min(20.0, seconds))
    w = case("mlp", 100, min(20.0, seconds), during=switch)
    print(f"serve mlp → tcn switch at 100 Hz: missed deadlines {w['missed_deadlines']} (without a switch "
          f"{s['missed_deadlines']}), p99 {w['p99_ms']:.3f} ms (without {s['p99_ms']:.3f} ms), now {w['model']}; "
          f"{_stalls_text(w['host_stalls'])}")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (other work on the machine inflates "
          f"the tails)")
    print(json.dumps({rate: {"p50_ms": max(r[m]["p50_ms"] for m in r), "p99_ms": max(r[m]["p99_ms"] for m in r),
                             "lost": sum(r[m]["lost"] for m in r),
                             "missed_deadlines": sum(r[m]["missed_deadlines"] for m in r),
                             "missed_in_host_stalls": sum(r[m]["host_stalls"]["missed_in_stalls"] for m in r),
                             "cpu_percent": max(r[m]["cpu_percent"] for m in r),
                             "models": {m: {k: r[m][k] for k in ("p50_ms", "p99_ms", "compute_p50_ms", "compute_p99_ms",
                                                                  "lost", "missed_deadlines", "cpu_percent")}
                                        for m in r}}
                      for rate, r in results.items()}))


def main(argv: list[str] | None = None) -> None:
    names = list(sys.argv[1:] if argv is None else argv) or list(BENCHMARKS)
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        raise SystemExit(f"unknown benchmark {', '.join(unknown)} (have {', '.join(BENCHMARKS)})")
    for name in names:
        BENCHMARKS[name]()


if __name__ == "__main__":
    main()
