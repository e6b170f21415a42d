"""The control port end to end: a participant switch between registered decoders, stop, resume,
status and shutdown, while an RDT emulator streams on 127.0.0.1."""

from __future__ import annotations

import pytest

from hhi_ml.config import compose
from hhi_ml.dataset.schema import WRENCH
from hhi_ml.live.control import parse, send
from hhi_ml.live.emulator import RdtEmulator
from hhi_ml.live.session import read_session
from live_helpers import assert_within_limits, run_serve, wait_for


@pytest.fixture(scope="module")
def registry(labelled_dataset, tmp_path_factory):
    """A SQLite store with decoder-P01 and decoder-P02 registered, both aliased ``production``."""
    import mlflow

    from hhi_ml.training import train_decoder

    root = tmp_path_factory.mktemp("registry")
    store = [f"tracking.uri=sqlite:///{root}/mlflow.db", f"tracking.artifacts={root}/artifacts"]
    for pid in ("P01", "P02"):
        # ridge: fitted at once, a 200 ms window to prime on the hand-over (the network case: test_guard_switching)
        train_decoder(compose("train", [f"dataset.dir={labelled_dataset}", f"data.participant={pid}", "model=ridge",
                                        "trainer.threads=1", "tracking.register=true", "tracking.log_plots=false",
                                        *store]))
        mlflow.MlflowClient(f"sqlite:///{root}/mlflow.db").set_registered_model_alias(f"decoder-{pid}", "production", "1")
    return store


def test_control_messages_are_checked():
    assert parse(b'{"cmd": "switch", "participant": "P03"}')[0] == {"cmd": "switch", "participant": "P03"}
    assert parse(b"stop")[1] == "not JSON"
    assert "cmd one of" in parse(b'{"cmd": "fly"}')[1]
    assert "participant" in parse(b'{"cmd": "switch"}')[1]


def test_switch_stop_resume_status_shutdown(registry, first_trial, serve_cfg, listener):
    x = first_trial[list(WRENCH)].to_numpy()
    answers = {}
    with RdtEmulator(x, 100.0, loop=True) as emu:
        cfg = serve_cfg("participant=P01", "source=netft", f"source.address=127.0.0.1:{emu.address[1]}",
                        "source.rate_hz=100", f"sink.address={listener.address}", "duration_s=20",
                        "envelope.watchdog.healthy_ms=200", "switch.ramp_ms=300", *registry)

        def during(loop):
            port = ("127.0.0.1", loop.control.address[1])
            assert wait_for(lambda: loop.envelope.state == "run", 10)
            answers["bad"] = send(port, {"cmd": "switch"})
            answers["switch"] = send(port, {"cmd": "switch", "participant": "P02"})
            answers["again"] = send(port, {"cmd": "switch", "participant": "P02"})  # one at a time
            assert wait_for(lambda: loop.slot.participant == "P02", 20)
            answers["stop"] = send(port, {"cmd": "stop"})
            assert wait_for(lambda: loop.envelope.state == "stopped", 5)
            answers["status"] = send(port, {"cmd": "status"})
            answers["resume"] = send(port, {"cmd": "resume"})
            assert wait_for(lambda: loop.envelope.state == "run", 5)
            answers["missing"] = send(port, {"cmd": "switch", "participant": "P09"})
            assert wait_for(lambda: not loop.slot.busy, 20)
            answers["shutdown"] = send(port, {"cmd": "shutdown"})

        summary = run_serve(cfg, during=during, timeout_s=60)
    assert answers["bad"]["ok"] is False and "participant" in answers["bad"]["error"]
    assert answers["switch"] == {"ok": True, "cmd": "switch", "model": "models:/decoder-P02@production",
                                 "state": "run", "participant": "P01"}
    assert answers["again"]["ok"] is False and "under way" in answers["again"]["error"]
    assert answers["status"]["state"] == "stopped" and answers["status"]["participant"] == "P02"
    assert answers["missing"]["ok"] is True  # accepted; the load fails in the background …
    assert summary["duration_s"] < 20 and summary["state"] == "stopped"  # shutdown ended it, at rest

    events = read_session(summary["session"], "events")
    kinds = events["kind"].tolist()
    assert kinds.index("switch:requested") < kinds.index("switch:handover") < kinds.index("switch:done")
    failed = events[events["kind"] == "switch:failed"]
    assert len(failed) == 1 and "decoder-P09" in failed["detail"].iloc[0]  # … and is reported; P02 serves on
    commands = read_session(summary["session"])
    t_req, t_hand = (events.loc[events["kind"] == k, "t"].iloc[0] for k in ("switch:requested", "switch:handover"))
    during_load = commands[(commands["t"] > t_req) & (commands["t"] < t_hand)]
    assert (during_load["kind"] == "sample").sum() > 0  # the loop went on commanding while it loaded (timing: make bench)
    assert {m["participant"] for m in listener.messages} == {"P01", "P02"}
    assert_within_limits(commands, cfg["envelope"])  # hand-over, stop and resume inside the envelope
    stop_at = events.loc[events["kind"] == "stop", "t"].iloc[0]
    assert (commands.loc[commands["t"] > stop_at, "state"].head(3) != "run").all()
