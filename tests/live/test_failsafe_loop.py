"""Every exit of the serving loop leaves the robot at rest; stale samples are never commanded; the
guard stops; a lost channel does not poison a later decoder; the loop's logs are bounded.

Loops assembled here (failsafe_helpers) run for about a second each on an in-process source;
the SIGTERM test runs a real ``hhi-ml serve``, bounded by timeouts."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from failsafe_helpers import ConstantSlot, ListSink, PacedSource, make_loop, serve_config, when_running
from hhi_ml.dataset.schema import WRENCH
from hhi_ml.errors import HhiError
from hhi_ml.live.emulator import RdtEmulator
from hhi_ml.live.envelope import LIMITED, RUN, STOPPED, STOPPING, Envelope, EnvelopeConfig
from hhi_ml.live.net import parse_address
from hhi_ml.live.sinks import UdpSink
from live_helpers import free_port, wait_for

MOVING = ("run", "limited")


def _rest_tail(messages: list[dict], n: int = 5) -> list[tuple]:
    return [(m["v"], m["omega"], m["state"]) for m in messages[-n:]]


# -- 1. every exit path: zero twists, state stopped, before the sockets close ----------------------
def test_an_exception_mid_run_sends_zero_twists_before_it_is_raised(listener):
    sink = UdpSink(parse_address(listener.address, "sink.address"))
    loop = make_loop(PacedSource(), ConstantSlot(v=0.8), [sink], duration_s=10)

    def crash():
        raise OverflowError("math range error (injected while driving at 0.8 m/s)")

    trigger = when_running(loop, 0.79, crash)
    try:
        with pytest.raises(OverflowError, match="injected"):
            loop.run()
    finally:
        sink.close()
    assert trigger["done"]
    assert wait_for(lambda: len(listener.messages) >= 5 and listener.messages[-1]["v"] == 0.0, 2)
    time.sleep(0.05)  # any late datagram
    msgs = listener.messages
    moving = [m for m in msgs if m["state"] in MOVING]
    assert moving and moving[-1]["v"] >= 0.79  # it was driving at ~0.8 m/s when the exception came
    assert _rest_tail(msgs) == [(0.0, 0.0, "stopped")] * 5  # then, before the socket closed: rest, several times
    print("crash trace (v, omega, state), the last 7:", [(round(m["v"], 3), m["omega"], m["state"]) for m in msgs[-7:]])
    assert loop.envelope.state == STOPPED and any(k == "rest" for _, k, _ in loop.events)


def test_a_sources_error_mid_run_rests_the_robot_and_is_raised_for_the_cli():
    from hhi_ml.errors import HhiError

    source, sink = PacedSource(), ListSink()
    loop = make_loop(source, ConstantSlot(v=0.8), [sink], duration_s=10)

    def refuse(seq):  # what a source says when it measures a rate that is not the configured one
        if loop.envelope.state == "run" and loop.envelope.twist[0] >= 0.5:
            raise HhiError("source.rate_hz=1000: the sensor streams at 100 Hz (measured over 1 s)")

    source.on_read = refuse
    with pytest.raises(HhiError, match="rate_hz"):
        loop.run()
    assert max(m["v"] for m in sink.messages) >= 0.5
    assert _rest_tail(sink.messages) == [(0.0, 0.0, "stopped")] * 5


def test_the_first_interrupt_stops_within_the_envelope_a_second_aborts_with_zeros():
    sink = ListSink()
    loop = make_loop(PacedSource(), ConstantSlot(v=0.8), [sink], duration_s=10)

    def interrupt():
        raise KeyboardInterrupt

    when_running(loop, 0.79, interrupt)
    summary = loop.run()  # the first Ctrl-C ends the session once the robot is at rest
    v = [m["v"] for m in sink.messages]
    assert summary["state"] == "stopped" and summary["duration_s"] < 5 and max(v) >= 0.79
    peak = int(np.argmax(v))
    assert all(b <= a + 1e-12 for a, b in zip(v[peak:], v[peak + 1:]))  # braked down, never up again
    assert _rest_tail(sink.messages) == [(0.0, 0.0, "stopped")] * 5

    sink2 = ListSink()
    again = make_loop(PacedSource(), ConstantSlot(v=0.8), [sink2], duration_s=10)
    state = {"n": 0}
    step = again.shaper.step

    def twice(v, w, dt):  # Ctrl-C at 0.8 m/s, and again while it brakes
        if (again.envelope.state == "run" and again.envelope.twist[0] >= 0.79 and state["n"] == 0) or \
                (again.envelope.state == "stopping" and again.envelope.twist[0] < 0.6 and state["n"] == 1):
            state["n"] += 1
            raise KeyboardInterrupt
        return step(v, w, dt)

    again.shaper.step = twice
    with pytest.raises(KeyboardInterrupt):
        again.run()
    assert state["n"] == 2
    stopping = [m for m in sink2.messages if m["state"] == "stopping"]
    assert stopping and stopping[-1]["v"] > 0.3  # aborted while still moving …
    assert _rest_tail(sink2.messages) == [(0.0, 0.0, "stopped")] * 5  # … and the robot was still sent rest


def _start_serve(cmd: list[str]) -> tuple[subprocess.Popen, list[str]]:
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True).start()
    return proc, lines


def test_sigterm_is_the_first_ctrl_c_robot_at_rest_summary_printed_session_merged(live_decoders, first_trial,
                                                                                  tmp_path, listener):
    hhi = str(Path(sys.executable).with_name("hhi-ml"))
    store = [f"tracking.uri=sqlite:///{tmp_path}/mlflow.db", f"tracking.artifacts={tmp_path}/artifacts"]
    with RdtEmulator(first_trial[list(WRENCH)].to_numpy(), 100.0, loop=True) as emu:
        proc, lines = _start_serve(
            [hhi, "serve", f"model={live_decoders['P01']}", "source=netft", f"source.address=127.0.0.1:{emu.address[1]}",
             "source.rate_hz=100", f"sink.address={listener.address}", f"control.address=127.0.0.1:{free_port()}",
             "duration_s=120", "envelope.watchdog.healthy_ms=200", "realtime.priority=null",
             f"record.dir={tmp_path}/s", *store])
        try:
            assert wait_for(lambda: any(line.startswith("serving") for line in lines), 120, 0.05), proc.stderr.read()
            assert wait_for(lambda: len(listener.messages) > 50, 20)  # commanding
            t_term = time.monotonic()
            proc.send_signal(signal.SIGTERM)
            code = proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(10)
    assert code == 0, proc.stderr.read()[-2000:]
    summary = json.loads(lines[-1])
    print("SIGTERM: exit", code, "after", round(time.monotonic() - t_term, 2), "s; state", summary["state"],
          "commands", summary["commands"], "session", summary["session"])
    assert summary["state"] == "stopped" and summary["duration_s"] < 100
    session = Path(summary["session"])
    assert (session / "commands.parquet").is_file() and (session / "events.parquet").is_file()
    assert not (session / ".chunks").exists()  # merged, not left in chunks
    assert json.loads((session / "session.json").read_text())["finished"] is True
    from hhi_ml.live.session import read_session

    kinds = read_session(session, "events")["kind"].tolist()
    assert "interrupt" in kinds and "rest" in kinds
    assert _rest_tail(listener.messages) == [(0.0, 0.0, "stopped")] * 5


# -- 3. staleness by the kernel's receive stamp ------------------------------------------------------
def _stale_run(make_stale):
    sink = ListSink()
    source = PacedSource()
    loop = make_loop(source, ConstantSlot(v=0.8), [sink], duration_s=1.0)
    marks = {}

    def start():
        marks["seq"] = source._next + 1  # what comes from the next read on
        make_stale(source, marks["seq"])

    when_running(loop, 0.5, start)
    summary = loop.run()
    return loop, summary, sink.messages, marks["seq"]


def test_a_backlog_older_than_the_timeout_is_never_commanded():
    def backlog(source, first):  # from here on every sample reaches the loop 300 ms after the kernel stamped it
        source.age = lambda seq: 0.3 if seq >= first else 0.0

    loop, summary, msgs, first = _stale_run(backlog)
    stale = [m for m in msgs if m["seq"] >= first]
    assert len(stale) > 30
    assert all(m["state"] not in MOVING for m in stale)  # not one stale sample drove the robot
    v = [m["v"] for m in stale]
    peak = int(np.argmax(v))  # (the acceleration it had falls within the jerk limit: v may rise a little first)
    assert peak < 10 and all(b <= a + 1e-12 for a, b in zip(v[peak:], v[peak + 1:])) and v[-1] == 0.0  # braked, held
    timeouts = [d for _, k, d in loop.events if k == "fault:timeout"]
    assert timeouts and "ms ago" in timeouts[0] and summary["envelope"]["timeouts"] >= 1


def test_a_loop_stall_longer_than_the_timeout_is_a_timeout():
    def stall(source, first):  # the loop's thread is held 300 ms once (a blocked write, a page fault)
        def once(seq, done=[]):
            if seq >= first and not done:
                done.append(1)
                time.sleep(0.3)
        source.on_read = once

    loop, summary, msgs, first = _stale_run(stall)
    after = [m for m in msgs if m["seq"] >= first]
    assert after and after[0]["state"] == "stopping"  # the first command after the stall brakes
    assert any("stalled" in d for _, k, d in loop.events if k == "fault:timeout")


# -- 5. the guard stops, and lost channels do not poison a later decoder -----------------------------
def test_out_of_distribution_input_slows_then_stops_and_holds_until_resumed():
    cfg = EnvelopeConfig.from_dict(serve_config()["envelope"])
    stop_after = getattr(cfg, "stop_after_s", 2.0)
    assert stop_after == 2.0  # the shipped default (conf/envelope/walking.yaml)
    env, t, dt, states = Envelope(cfg, 0.01), 0.0, 0.01, []

    def step(ood: bool):
        nonlocal t
        t += dt
        env.sample(t)
        if ood:
            env.out_of_distribution(t, "Fz = 900 is 20 SD from the training mean")
        states.append(env.step(1.0, 0.0, t)[2])

    while env.state != RUN:
        step(False)
    start = len(states)
    for _ in range(int((stop_after + 1.5) / dt)):  # out of distribution without a break, past stop_after_s
        step(True)
    ood = states[start:]
    limited_for = ood.index(STOPPING) * dt
    assert set(ood[:ood.index(STOPPING)]) == {LIMITED} and abs(limited_for - stop_after) <= 2 * dt
    assert ood[-1] == STOPPED and env.latched and env.counts["guard_stops"] == 1
    for _ in range(int(3 * (cfg.clear_s + cfg.healthy_s) / dt)):  # in distribution again, healthy: still held
        step(False)
    assert set(states[-10:]) == {STOPPED}
    env.resume(t)
    for _ in range(int((cfg.healthy_s + 0.1) / dt)):
        step(False)
    assert env.state == RUN  # a person looked and resumed
    with pytest.raises(HhiError, match="stop_after_s"):  # never shorter than an episode's break
        EnvelopeConfig.from_dict({**serve_config()["envelope"], "guard": {"clear_ms": 500, "stop_after_s": 0.2}})


@pytest.fixture(scope="module")
def planar_and_full(labelled_dataset, tmp_path_factory):
    """Ridge decoders of P01: one reading the planar channels (Fx, Fz, Ty), one reading all six."""
    from hhi_ml.config import compose
    from hhi_ml.training import train_decoder

    root = tmp_path_factory.mktemp("planar")
    out = {}
    for name, inputs in (("planar", "planar"), ("full", "all")):
        cfg = compose("train", [f"dataset.dir={labelled_dataset}", "data.participant=P01", "model=ridge",
                                f"data.inputs={inputs}", "trainer.threads=1"])
        out[name] = str(train_decoder(cfg, track=False).decoder.save(root / name))
    return out


def test_a_nan_on_a_channel_not_read_does_not_poison_a_later_decoder(planar_and_full, first_trial):
    from hhi_ml.live.emulator import resample_trial
    from hhi_ml.live.switching import DecoderSlot, prepare
    from hhi_ml.models.decoders import Decoder

    planar, full = (Decoder.load(planar_and_full[k]) for k in ("planar", "full"))
    assert "Fy" not in planar.inputs and "Fy" in full.inputs
    wrench = resample_trial(first_trial.iloc[:200], 1000.0)  # 1 kHz: the low-pass filter is in the path
    fy = list(WRENCH).index("Fy")

    def row(seq):
        x = wrench[min(seq, len(wrench) - 1)].copy()
        if 100 <= seq < 300:
            x[fy] = math.nan  # a loose cable on a channel the serving decoder does not read
        return x

    source = PacedSource(1000.0, row)
    slot = DecoderSlot(prepare(planar, "planar", "P01", 8.0, 4.0), ramp_steps=5)
    sink = ListSink()
    loop = make_loop(source, slot, [sink], rate_in=1000.0, duration_s=1.0)
    asked = {}

    def switch(seq):  # Fy finite again for 100 ms: hand over to the decoder that reads it
        if seq >= 400 and not asked:
            asked["error"] = slot.request("full", "P01", lambda uri: full, 8.0, 4.0)

    source.on_read = switch
    loop.run()
    kinds = [k for _, k, _ in loop.events]
    assert asked == {"error": None} and "switch:handover" in kinds
    assert "switch:done" in kinds and slot.active.uri == "full"  # the hand-over completed
    assert kinds.count("channel:lost") == 1 and kinds.count("channel:recovered") == 1
    done_at = next(t for t, k, _ in loop.events if k == "switch:done")
    assert all(math.isfinite(m["v"]) and math.isfinite(m["omega"]) for m in sink.messages)
    assert sum(m["t"] > done_at for m in sink.messages) > 10  # it served on with the new decoder


# -- the live-b contract: a restart in the stream, a source's events --------------------------------
def test_a_restart_marked_by_the_source_resets_the_window_and_its_events_are_logged():
    from hhi_ml.live import batch

    RESTART = getattr(batch, "RESTART", -1)  # noqa: N806 (live/batch.py: a gap < 0 begins a new stream)
    source = PacedSource()
    source.gap = lambda seq: RESTART if seq == 60 else 0
    slot = ConstantSlot()
    loop = make_loop(source, slot, [ListSink()], duration_s=0.8)

    def restart_event(seq, done=[]):
        if seq >= 60 and not done:
            done.append(1)
            source.events.append((time.monotonic(), "source:restart", "sequence 1 after 60"))

    source.on_read = restart_event
    summary = loop.run()
    assert summary["discontinuities"] == 1 and slot.resets == 1
    assert ("source:restart", "sequence 1 after 60") in [(k, d) for _, k, d in loop.events] and not source.events


# -- 6. bounded buffers: a long session's latencies and events ----------------------------------------
def test_latencies_and_events_are_kept_in_bounded_buffers_with_exact_totals():
    source = PacedSource()
    loop = make_loop(source, ConstantSlot(), [ListSink()], duration_s=0.7, latency_window=40, event_window=25)
    source.on_read = lambda seq: source.events.append((time.monotonic(), "source:test", str(seq)))  # an event a read
    summary = loop.run()
    assert summary["sample_commands"] > 50  # more than either buffer keeps
    assert len(loop.latencies) == len(loop.compute) == 40 and summary["latency_samples"] == summary["sample_commands"]
    assert len(loop.events) == 25 and loop.counts["events"] > 50
    newest = [d for _, k, d in loop.events if k == "source:test"]
    assert newest and int(newest[-1]) >= summary["sample_commands"] - 5  # the newest are kept, the oldest dropped
    assert math.isfinite(summary["p99_ms"]) and summary["p99_ms"] == pytest.approx(
        np.percentile(loop.latencies.values() * 1000, 99))


# -- 3. the status line never blocks the loop ----------------------------------------------------------
class BlockedTerminal:
    """A terminal whose writes block (Ctrl-S, a stalled SSH link) until released."""

    def __init__(self):
        self.release, self.writes = threading.Event(), 0

    def write(self, text):
        self.writes += 1
        self.release.wait(2)  # bounded: the test releases it (a loop stuck here misses 200 commands)
        return len(text)

    def flush(self):
        self.release.wait(2)

    def isatty(self):
        return True


def test_a_status_line_whose_terminal_blocks_does_not_stall_the_loop(monkeypatch):
    import rich.console

    from hhi_ml.live.sinks import StatusLine

    term = BlockedTerminal()
    real = rich.console.Console
    monkeypatch.setattr(rich.console, "Console", lambda **kw: real(file=term, force_terminal=True))  # its terminal
    status = StatusLine(every_s=0.05)
    try:
        sink = ListSink()
        loop = make_loop(PacedSource(), ConstantSlot(), [sink], duration_s=0.6, status=status)
        summary = loop.run()
        assert wait_for(lambda: term.writes >= 1, 2)  # the line was being written, and blocked
        assert summary["timer_commands"] <= 3 and summary["sample_commands"] >= 55  # the loop went on, on time
        assert summary["max_ms"] < 50 and summary["envelope"]["timeouts"] == 0
    finally:
        term.release.set()
        status.close()
