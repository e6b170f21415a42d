"""``make bench ARGS=serve``.

``serve`` on an RDT emulator (its own process) on 127.0.0.1 at 100 Hz and 1 kHz, mlp and tcn
decoders, recording on: receive → command-out latency, lost samples, missed deadlines (a command
later than one decoder period after its sample), CPU of the serving process; then a participant
switch under load. Targets on 2 cores: p99 ≤ 2 ms at 1 kHz, none lost at 100 Hz, no missed
deadlines. ``HHI_ML_BENCH_SERVE_S`` shortens the 60 s runs. Last line: JSON by input rate."""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from hhi_ml.bench.common import default_dataset, train_p01


def run() -> None:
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
    dataset = default_dataset()
    decoders = {m: str(train_p01(m).decoder.save(tmp / m)) for m in ("mlp", "tcn")}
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
