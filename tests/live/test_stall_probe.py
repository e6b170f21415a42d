"""The stall probe: a bare sleeper's late wake-ups, and which missed deadlines fell in them."""

import json
import subprocess
import sys
import time

from hhi_ml.live import stall_probe


def test_a_late_wake_up_is_recorded_with_when_it_was_due(monkeypatch):
    # A simulated clock: the probe's sleeps advance it exactly, so the only stall is the one put in
    # (on a loaded machine the real clock adds stalls of its own, which this test is not about).
    clock, calls = [100.0], []

    def sleep(s):
        calls.append(s)
        clock[0] += s + (0.03 if len(calls) == 5 else 0.0)  # the 5th sleep: the machine stops for 30 ms

    monkeypatch.setattr(stall_probe.time, "sleep", sleep)
    monkeypatch.setattr(stall_probe.time, "monotonic", lambda: clock[0])
    result = stall_probe.probe(0.2, period_s=0.001, threshold_s=0.015)
    assert result["wakeups"] == len(calls) == 170  # 0.2 s of 1 ms sleeps, 30 ms of them lost to the stall
    (stall,) = result["stalls"]
    assert abs(stall[0] - 100.005) < 1e-9 and abs(stall[1] - stall[0] - 0.03) < 1e-9  # due after the 5th sleep, 30 ms late


def test_overlap_of_late_commands_and_stalls_is_counted_by_interval():
    stalls = [[10.0, 10.02], [20.0, 20.05]]
    commands = [(9.99, 10.001), (10.03, 10.04), (19.0, 20.01), (30.0, 30.1)]
    assert stall_probe.overlapping(commands, stalls) == 2
    assert stall_probe.overlapping([], stalls) == 0 and stall_probe.overlapping(commands, []) == 0


def test_the_command_line_prints_one_json_object_and_refuses_a_bad_duration():
    out = subprocess.run([sys.executable, "-m", "hhi_ml.live.stall_probe", "--seconds", "0.2", "--priority", "0"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    said = json.loads(out.stdout)
    assert said["scheduling"] == "normal scheduling" and said["wakeups"] > 10 and isinstance(said["stalls"], list)
    bad = subprocess.run([sys.executable, "-m", "hhi_ml.live.stall_probe", "--seconds", "0"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--seconds=0.0: expected" in bad.stderr


def test_one_probe_per_cpu_each_pinned_to_its_own():
    import os

    probes = stall_probe.start_all(0.3, priority=0)
    said = stall_probe.collect(probes, timeout_s=60)
    assert sorted(p["cpu"] for p in said) == sorted(os.sched_getaffinity(0))
    assert all(p["wakeups"] > 10 for p in said)
    bad = subprocess.run([sys.executable, "-m", "hhi_ml.live.stall_probe", "--seconds", "0.1", "--cpu", "999"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--cpu=999: expected one of" in bad.stderr
