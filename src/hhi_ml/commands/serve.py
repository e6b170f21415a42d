"""``hhi-ml serve model=<uri> source=netft …``: a decoder on a live force sensor, driving a robot.

The work is :func:`hhi_ml.live.factory.serve`; this points MLflow at the store (for
``models:/decoder-<participant>@<alias>`` and run URIs) and prints the session's summary.

SIGTERM — how systemd and ``docker stop`` end a service — is taken as the first Ctrl-C: the
robot is brought to rest within the envelope, the summary printed, the recording merged. A
second SIGTERM (or Ctrl-C) aborts; the loop still sends its zero twists first.
"""

from __future__ import annotations

import contextlib
import json
import signal
import sys
import threading

from omegaconf import DictConfig

from hhi_ml.config import to_primitive
from hhi_ml.live.factory import decoder_uri, serve
from hhi_ml.tracking.models import load_decoder
from hhi_ml.tracking.runs import configure, resolve_model_uri


def _print_ready(loop) -> None:
    control = loop.control.address if loop.control else None
    print(f"serving {loop.slot.active.uri} ({loop.slot.participant or 'participant unknown'}) from "
          f"{loop.source.kind} at {loop.source.rate_hz:g} Hz → decoder {loop.slot.sample_rate_hz:g} Hz"
          + (f"; control on {control[0]}:{control[1]}" if control else ""), flush=True)


class Terminated(KeyboardInterrupt):
    """A SIGTERM that aborts: before the loop serves, or a second one."""


@contextlib.contextmanager
def sigterm_ends_the_session(holder: dict):
    """While serving, SIGTERM asks the loop to end as a first Ctrl-C does (``holder["loop"]``,
    once it is up); before that, or the second time, it aborts (:class:`Terminated`)."""
    if threading.current_thread() is not threading.main_thread():  # signals reach the main thread only
        yield
        return

    def handler(signum, _frame):
        loop = holder.get("loop")
        if loop is None or not loop.interrupt(f"signal {signal.Signals(signum).name}"):
            raise Terminated(f"a second {signal.Signals(signum).name}" if loop else signal.Signals(signum).name)

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run(cfg: DictConfig) -> dict:
    plain = to_primitive(cfg)
    decoder_uri(plain)  # no model named: say so before anything is opened
    # at start-up, not on the first switch: importing MLflow in the loop's background would stall it
    import mlflow.pyfunc  # noqa: F401

    configure(cfg.tracking.uri, cfg.tracking.artifacts, cfg.tracking.experiment)
    holder: dict = {}

    def ready(loop) -> None:
        holder["loop"] = loop
        _print_ready(loop)

    try:
        with sigterm_ends_the_session(holder):
            summary = serve(plain, lambda uri: load_decoder(resolve_model_uri(uri)), on_ready=ready)
    except Terminated as exc:
        print(f"hhi-ml serve: aborted by {exc}; zero twists were sent and what was recorded is kept", file=sys.stderr)
        raise SystemExit(128 + signal.SIGTERM) from None
    keys = ("duration_s", "commands", "p50_ms", "p99_ms", "missed_deadlines", "lost", "state", "participant",
            "source", "envelope", "session")  # source: lost, duplicates, reordered, wrong_size, warnings, faults
    print(json.dumps({k: summary.get(k) for k in keys}, default=str))
    return summary
