"""``serve`` end to end on 127.0.0.1: an RDT emulator in, commands out, faults injected."""

from __future__ import annotations

import json
import socket
import threading
import time

import numpy as np
import pytest

from hhi_ml.dataset.schema import WRENCH
from hhi_ml.live.emulator import RdtEmulator, resample_trial
from hhi_ml.live.session import read_session
from hhi_ml.models.decoders import Decoder
from live_helpers import assert_stops_after, assert_within_limits, run_serve, wait_for


def _netft(emu, rate=100):
    return ["source=netft", f"source.address=127.0.0.1:{emu.address[1]}", f"source.rate_hz={rate}"]


def test_served_commands_equal_offline_predict(live_decoders, first_trial, serve_cfg, listener, tmp_path):
    n = 250
    with RdtEmulator(first_trial[list(WRENCH)].to_numpy()[:n], 100.0) as emu:
        cfg = serve_cfg(f"model_uri={live_decoders['ridge']}", *_netft(emu), f"sink.address={listener.address}",
                        "duration_s=4")
        summary = run_serve(cfg)
        stopped_stream = wait_for(lambda: any(c == 0 for c, _ in emu.commands), 2)  # the stop command on exit
    decoder = Decoder.load(live_decoders["ridge"])
    assert decoder.delay == 5 and decoder.history > 1  # 50 ms early, a window of past wrench
    commands = read_session(summary["session"])
    decoded = commands[commands["kind"] != "timer"]
    assert decoded["seq"].tolist() == list(range(1, n + 1))  # every sample decoded once, in order
    inputs = read_session(summary["session"], "inputs")
    offline = decoder.predict_frame(inputs.assign(block=0, trial=0, time=inputs["t_source"]))
    np.testing.assert_allclose(decoded[["v_decoded", "omega_decoded"]].to_numpy(), offline.to_numpy(),
                               rtol=1e-12, atol=1e-12, equal_nan=True)  # the served stream is offline predict
    on_dataset = decoder.predict_frame(first_trial.iloc[:n]).to_numpy()
    np.testing.assert_allclose(decoded[["v_decoded", "omega_decoded"]].to_numpy(), on_dataset, atol=1e-4,
                               equal_nan=True)  # and the dataset's own samples, up to one count of 1e-6 N
    assert np.isnan(decoded["v_decoded"].iloc[:decoder.delay + decoder.history - 1]).all()
    assert summary["lost"] == 0 and summary["state"] == "stopped" and stopped_stream
    assert wait_for(lambda: len(listener.messages) >= summary["commands"], 2)
    msgs = listener.messages
    assert set(msgs[0]) == {"seq", "t", "v", "omega", "state", "participant"}
    assert {m["participant"] for m in msgs} == {"P01"} and msgs[-1]["state"] == "stopped" and msgs[-1]["v"] == 0
    assert "run" in {m["state"] for m in msgs} and max(m["v"] for m in msgs) > 0.2  # it did drive
    assert [m["seq"] for m in msgs if m["seq"] > 0] == sorted(m["seq"] for m in msgs if m["seq"] > 0)
    assert_within_limits(commands, cfg["envelope"])


def test_faults_on_the_wire_stop_the_robot_and_the_loop_survives(live_decoders, first_trial, serve_cfg):
    n = 420
    x = first_trial[list(WRENCH)].to_numpy()[:n]
    fz = WRENCH.index("Fz")
    stats = Decoder.load(live_decoders["P01"]).input_stats
    script = {60: ("reorder",), 70: ("duplicate",), 80: ("garbage",), 90: ("burst", 6),
              140: ("pause", 0.3),  # a dropout longer than the watchdog's timeout
              200: ("status", 0x40000000),  # a fault status
              260: ("value", fz, 5000.0),  # beyond the transducer's range
              265: ("drop",), 266: ("drop",),
              330: ("value", fz, float(stats.mean[fz] + 20 * stats.std[fz])),  # in range, far out of distribution
              331: ("value", fz, float(stats.mean[fz] + 20 * stats.std[fz]))}
    with RdtEmulator(x, 100.0, script=script) as emu:
        cfg = serve_cfg(f"model_uri={live_decoders['P01']}", *_netft(emu), "sink=none", "duration_s=5.5",
                        "envelope.watchdog.healthy_ms=300")
        summary = run_serve(cfg)
    commands, events = read_session(summary["session"]), read_session(summary["session"], "events")
    src = summary["source"]
    assert (src["reordered"], src["duplicates"], src["wrong_size"], src["faults"]) == (1, 1, 1, 1)
    assert src["lost"] == 3  # two dropped, one overtaken
    kinds = set(events["kind"])
    assert {"fault:timeout", "fault:status", "fault:range", "guard", "state:limited", "state:stopping"} <= kinds
    assert summary["envelope"]["out_of_distribution"] >= 1 and summary["skipped"] >= 1  # the burst
    assert commands["v"].max() > 0.2  # it was moving when the faults came
    assert assert_stops_after(commands, events, ("timeout", "status", "range"), cfg["envelope"]) >= 2
    assert_within_limits(commands, cfg["envelope"])
    assert summary["state"] == "stopped" and commands["v"].iloc[-1] == 0


def _udp_sender(port, rows, rate=100.0):
    """Send JSON datagrams (already encoded) at ``rate`` from a thread."""
    def go():
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            t0 = time.monotonic()
            for i, data in enumerate(rows):
                time.sleep(max(0.0, t0 + i / rate - time.monotonic()))
                s.sendto(data, ("127.0.0.1", port))
    thread = threading.Thread(target=go, daemon=True)
    thread.start()
    return thread


def test_udp_json_source_with_nan_null_and_malformed(live_decoders, first_trial, serve_cfg):
    from live_helpers import free_port

    port = free_port()
    rows = []
    for i, r in enumerate(first_trial[list(WRENCH)].to_numpy()[:200]):
        msg = {"t": i / 100.0, **dict(zip(WRENCH, r.tolist()))}
        if i == 80:
            msg["Fz"] = float("nan")
        if i == 120:
            msg["Ty"] = None
        data = json.dumps(msg).encode()
        rows.append(b"not json" if i == 40 else data)
        if i == 60:
            rows.append(data)  # a duplicate (same t)
    cfg = serve_cfg(f"model_uri={live_decoders['P01']}", "source=udp", f"source.address=127.0.0.1:{port}",
                    "sink=none", "duration_s=2.6", "envelope.watchdog.healthy_ms=200")
    sender = {}
    summary = run_serve(cfg, during=lambda loop: sender.setdefault("t", _udp_sender(port, rows)))
    sender["t"].join(5)
    events = read_session(summary["session"], "events")
    nan_faults = events[events["kind"] == "fault:nan"]
    assert len(nan_faults) == 2 and summary["unhealthy_samples"] == 2
    assert summary["source"]["malformed"] == 1 and summary["source"]["duplicates"] == 1
    commands = read_session(summary["session"])
    assert np.isfinite(commands[commands["kind"] != "timer"]["v_decoded"].iloc[10:]).all()  # NaN never reached the decoder
    assert_within_limits(commands, cfg["envelope"])


def test_fast_input_is_filtered_to_the_decoders_rate_and_drives_a_simulated_robot(live_decoders, first_trial,
                                                                                   serve_cfg):
    wrench = resample_trial(first_trial.iloc[:150], 1000.0)  # 1.5 s at 1 kHz
    with RdtEmulator(wrench, 1000.0, ft_step=7) as emu:
        cfg = serve_cfg(f"model_uri={live_decoders['P01']}", *_netft(emu, 1000), "sink=none", "backend=kinematic",
                        "status=true", "duration_s=2.5", "envelope.watchdog.healthy_ms=200")
        summary = run_serve(cfg)
    commands = read_session(summary["session"])
    decoded = commands[commands["kind"] != "timer"]
    assert 140 <= len(decoded) <= 151  # 1 kHz → 100 Hz
    assert summary["filter_delay_ms"] == pytest.approx(1000 * 2.613 / (2 * np.pi * 25), rel=0.02)  # Butterworth, n=4
    offline = Decoder.load(live_decoders["P01"]).predict_frame(decoded.assign(block=0, trial=0, time=decoded["t_source"]))
    np.testing.assert_allclose(decoded[["v_decoded", "omega_decoded"]].to_numpy(), offline.to_numpy(), rtol=1e-12)
    robot = summary["loop"].sinks[0]
    assert robot.steps == summary["commands"] and robot.state.x > 0.05  # the kinematic base moved forward
    assert_within_limits(commands, cfg["envelope"])
