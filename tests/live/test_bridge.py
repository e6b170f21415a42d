"""The robot-side watchdog (issue 19, item 7): twists forwarded, zero on silence, nothing malformed passed on."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from hhi_ml.live.bridge import Bridge, main, parse_twist

TIMEOUT_S, REPEAT_S = 0.1, 0.02


def _twist(seq, v=0.4, omega=0.1, t=None):
    return json.dumps({"seq": seq, "t": time.monotonic() if t is None else t, "v": v, "omega": omega, "state": "run",
                       "participant": "P01"}).encode()


@pytest.mark.parametrize("data", [b"[" * 4000, b"not json", b'{"v": 1e400, "omega": 0, "t": 1}', b'{"v": NaN, "omega": 0, "t": 1}',
                                  b'{"v": 0.5, "t": 1}', b'{"v": true, "omega": 0, "t": 1}', b'[0.5, 0]', b"\xff",
                                  b'{"v": 0.5, "omega": 0, "t": 1}' + b" " * 3000])
def test_what_is_not_a_twist_is_never_forwarded(data):
    assert isinstance(parse_twist(data), str)


def test_forwards_twists_and_sends_zero_after_the_timeout_while_silent():
    out, lock = [], threading.Lock()

    def collect(twist):
        with lock:
            out.append(twist)

    bridge = Bridge(("127.0.0.1", 0), collect, timeout_s=TIMEOUT_S, repeat_s=REPEAT_S)
    stop = threading.Event()
    runner = threading.Thread(target=bridge.run, kwargs={"duration_s": 3.0, "should_stop": stop.is_set}, daemon=True)
    runner.start()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        for seq in range(1, 6):
            tx.sendto(_twist(seq), bridge.address)
            tx.sendto(b'{"v": Infinity, "omega": 0, "t": 1}', bridge.address)  # never forwarded
            time.sleep(0.02)
        tx.sendto(_twist(99, t=time.monotonic() - 0.5), bridge.address)  # overtaken by newer twists: stale
        last = time.monotonic()
        time.sleep(TIMEOUT_S + 0.15)  # silence: the sender is gone
    stop.set()
    runner.join(2)
    assert not runner.is_alive()
    forwarded = [m for m in out if m["kind"] == "forward"]
    zeros = [m for m in out if m["kind"] == "zero"]
    assert [m["seq"] for m in forwarded] == [1, 2, 3, 4, 5] and all(m["v"] == 0.4 for m in forwarded)
    assert bridge.counts["malformed"] == 5 and bridge.counts["late"] == 1
    silent = [m for m in zeros if m["t"] > forwarded[-1]["t"]]
    first = silent[0]["t"] - forwarded[-1]["t"]
    print(f"bridge: first zero {first * 1000:.0f} ms after the last twist (timeout {TIMEOUT_S * 1000:.0f} ms), "
          f"{len(silent)} zeros while silent")
    assert TIMEOUT_S - 0.005 <= first <= TIMEOUT_S + 0.05, first  # zero within the timeout, and not before it
    assert len(silent) >= 3 and all(m["v"] == m["omega"] == 0 for m in silent)  # repeated while silent, and on exit
    assert silent[0]["t"] - last < TIMEOUT_S + 0.05
    assert out[-1]["kind"] == "zero"  # the last word is rest


def test_silence_from_the_start_is_silence():
    out = []
    bridge = Bridge(("127.0.0.1", 0), out.append, timeout_s=TIMEOUT_S, repeat_s=REPEAT_S)
    started = time.monotonic()
    bridge.run(duration_s=0.2)
    assert out and out[0]["kind"] == "zero" and TIMEOUT_S - 0.005 <= out[0]["t"] - started <= TIMEOUT_S + 0.05


def test_forwards_to_a_udp_address(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as robot:
        robot.bind(("127.0.0.1", 0))
        robot.settimeout(1.0)
        code = main(["--listen", "127.0.0.1:0", "--forward", "%s:%d" % robot.getsockname(), "--timeout-ms", "50",
                     "--duration-s", "0.3"])
        first = json.loads(robot.recv(4096))  # nobody sent a twist: the timeout's zero came
    assert code == 0 and first["v"] == 0 and first["kind"] == "zero"
    assert "listening on 127.0.0.1:" in capsys.readouterr().err


def test_command_line_help_and_one_line_errors(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0 and "--timeout-ms" in capsys.readouterr().out
    assert main(["--listen", "nowhere"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--listen='nowhere': expected HOST:PORT" in err
    assert main(["--timeout-ms", "0", "--listen", "127.0.0.1:0"]) == 2
    assert "expected positive times" in capsys.readouterr().err


def test_runs_as_a_module_and_sigterm_ends_it_with_zeros():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as robot:
        robot.bind(("127.0.0.1", 0))
        robot.settimeout(5.0)
        proc = subprocess.Popen([sys.executable, "-m", "hhi_ml.live.bridge", "--listen", "127.0.0.1:0", "--forward",
                                 "%s:%d" % robot.getsockname(), "--timeout-ms", "100", "--repeat-ms", "1000"],
                                stderr=subprocess.PIPE, text=True)
        try:
            assert "listening on" in proc.stderr.readline()
            assert json.loads(robot.recv(4096))["kind"] == "zero"  # the first silence
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(5) == 0
            robot.settimeout(0.5)
            after = [json.loads(robot.recv(4096)) for _ in range(3)]  # the exit's zeros
        finally:
            proc.kill()
            proc.wait(5)
    assert all(m["v"] == 0 and m["kind"] == "zero" for m in after)
