"""From a plain configuration (the resolved ``conf/serve.yaml``) to a running session.

:func:`serve` builds the source, the decoder slot, the filter, the shaper, the envelope, the
sinks, the control port and the recorder, runs the loop and always closes what it opened —
the source's stop command, the robot at rest, the recording finished — also when it fails:
the loop sends its zero twists on every exit before it returns or raises (so before any sink
is closed here), and one thing failing to close does not leave the others open.
Nothing here knows Hydra or MLflow: decoders come from the ``load`` function it is given.
"""

from __future__ import annotations

import contextlib
import datetime
import sys
from pathlib import Path
from typing import Callable

from hhi_ml.config import conf_values
from hhi_ml.errors import HhiError
from hhi_ml.live.batch import CHANNELS
from hhi_ml.live.control import ControlPort
from hhi_ml.live.envelope import Envelope, EnvelopeConfig
from hhi_ml.live.guard import sensor_range
from hhi_ml.live.loop import ControlLoop
from hhi_ml.live.net import Clock, parse_address
from hhi_ml.live.resample import Resampler
from hhi_ml.live.session import SessionRecorder
from hhi_ml.live.sinks import RobotSink, StatusLine, UdpSink
from hhi_ml.live.switching import DecoderSlot, prepare
from hhi_ml.robot.shaper import shaper_from_config
from hhi_ml.robot.unicycle import DiffDriveRobot

SOURCES = ("netft", "udp", "replay", "lsl")


def decoder_uri(cfg: dict) -> str:
    if cfg.get("model_uri"):
        return str(cfg["model_uri"])
    if cfg.get("participant"):
        return f"models:/decoder-{cfg['participant']}@{cfg.get('alias') or 'production'}"
    raise HhiError("serve needs model=<run id | runs:/… | models:/… | directory> or participant=<id> "
                   "(with alias=…, default production)")


def shipped_source(src: dict) -> dict:
    """``source`` with the keys it leaves out taken from the shipped conf/source/<kind>.yaml: the one
    place of a sensor's range, start attempts and rate tolerance (no copies of them here)."""
    kind = src.get("kind")
    if kind not in SOURCES:
        raise HhiError(f"source.kind={kind!r}: expected one of {', '.join(SOURCES)} (source=netft|udp|replay|lsl)")
    return {**conf_values(f"source/{kind}.yaml"), **src}


def make_source(src: dict, clock: Clock, participant: str | None, decoder):
    src = shipped_source(src)
    kind = src.get("kind")
    tolerance = src.get("rate_tolerance")  # |measured / configured rate − 1| refused beyond this (not replay's)
    if kind == "netft":
        from hhi_ml.live.netft import (NetFTSource, calibration_port, config_calibration, read_calibration_tcp,
                                       read_calibration_xml)

        address = parse_address(src["address"], "source.address")
        how = src["calibration"]
        if how == "config":
            cal = config_calibration(src, address)  # its units confirmed by the sensor
        elif how == "tcp":
            cal = read_calibration_tcp(address[0], calibration_port(src, address))
        elif how == "xml":
            cal = read_calibration_xml(address[0], int(src["http_port"]))
        else:
            raise HhiError(f"source.calibration={how!r}: expected config, tcp or xml")
        return NetFTSource(address, float(src["rate_hz"]), cal, src.get("channels") or list(CHANNELS), clock,
                           start_attempts=int(src["start_attempts"]), retry_s=float(src["retry_ms"]) / 1000,
                           bias_on_start=bool(src["bias_on_start"]), rate_tolerance=float(tolerance))
    if kind == "udp":
        from hhi_ml.live.sources import UdpJsonSource

        return UdpJsonSource(parse_address(src["address"], "source.address"), float(src["rate_hz"]), clock,
                             rate_tolerance=float(tolerance))
    if kind == "replay":
        from hhi_ml.live.sources import ReplaySource

        frame, rate, where = replay_frame(src, participant or decoder.provenance.get("participant"))
        return ReplaySource(frame, rate, realtime=bool(src["realtime"]), where=where)
    if kind == "lsl":
        from hhi_ml.live.sources import LslSource

        return LslSource.find(src.get("name"), src.get("type"), src.get("channels") or list(CHANNELS),
                              float(src["resolve_timeout_s"]), src.get("rate_hz"),
                              rate_tolerance=float(tolerance))
    raise AssertionError(f"source.kind={kind!r} is in SOURCES without a branch here")  # shipped_source refused others


def replay_frame(src: dict, participant: str | None):
    """(frame with time + wrench, rate, description) of a dataset trial or a session's inputs."""
    if src.get("session"):
        from hhi_ml.live.session import read_meta, read_session

        inputs = read_session(src["session"], "inputs")
        rate = float(read_meta(src["session"])["source_rate_hz"])
        return inputs.rename(columns={"t_source": "time"}), rate, f"source.session={src['session']}"
    from hhi_ml.dataset.io import read_manifest, read_participant, resolve_participants

    manifest = read_manifest(src["dir"])
    pid = resolve_participants(manifest, [str(src.get("participant") or participant or next(iter(manifest.participants)))],
                               f"source.participant in {src['dir']}")[0]
    frame = read_participant(src["dir"], pid, manifest=manifest)
    block, trial = src.get("block"), src.get("trial")
    if block is None or trial is None:  # the first trial (of the block, if one is given)
        first = frame if block is None else frame[frame["block"] == int(block)]
        block, trial = (first[["block", "trial"]].iloc[0].tolist() if len(first) else (block, trial))
    part = frame[(frame["block"] == int(block)) & (frame["trial"] == int(trial))]
    if not len(part):
        raise HhiError(f"source.block={block} source.trial={trial}: no such trial of {pid} in {src['dir']}")
    return part.reset_index(drop=True), manifest.sample_rate_hz, f"{src['dir']} {pid} block {block} trial {trial}"


def fresh_dir(path) -> Path:
    """``path``, or ``path-2``, ``path-3``… if a session is there already: one is never overwritten."""
    path = Path(path)
    candidate, n = path, 1
    while candidate.exists() and any(candidate.iterdir()):
        n += 1
        candidate = path.with_name(f"{path.name}-{n}")
    return candidate


def realtime_priority(cfg: dict) -> int | None:
    """``realtime.priority``: the loop's SCHED_FIFO priority (1–99), or null for normal scheduling."""
    value = (cfg.get("realtime") or {}).get("priority")
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 99:
        raise HhiError(f"realtime.priority={value!r}: expected a whole number 1…99 (SCHED_FIFO), or null")
    return value


def close_all(opened: list, quiet: bool) -> None:
    """Close everything, newest first, each whatever the others did; the first failure raised
    after, unless ``quiet`` (an error is already on its way: that one is reported)."""
    first = None
    for thing in reversed(opened):
        try:
            thing.close()
        except Exception as exc:
            first = first or exc
    if first is not None and not quiet:
        raise first


def rest_commands(cfg: dict) -> int:
    """``rest_commands``: zero twists sent on every exit of the loop (at least one)."""
    value = cfg.get("rest_commands", 5)
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 100:
        raise HhiError(f"rest_commands={value!r}: expected a whole number 1…100 (zero twists sent, one a "
                       f"command period apart, whenever the loop ends)")
    return value


def serve(cfg: dict, load: Callable[[str], object], *, on_ready: Callable | None = None) -> dict:
    """Serve until ``duration_s``, a shutdown message or the end of a finite source; the summary.
    ``on_ready(server)`` is called once everything is open (tests learn the bound ports)."""
    clock, uri = Clock(), decoder_uri(cfg)
    limits = _guard_limits(cfg)
    active = prepare(load(uri), uri, cfg.get("participant"), *limits)
    active.participant = active.participant or active.decoder.provenance.get("participant")
    rate = active.predictor.sample_rate_hz
    envelope = Envelope(EnvelopeConfig.from_dict(cfg["envelope"]), 1.0 / rate)
    robot = DiffDriveRobot.from_config(cfg["robot"])
    shaper = shaper_from_config(robot, cfg["shaper"])
    src = shipped_source(cfg["source"])
    ranges = sensor_range(src.get("range"))
    opened, ended = [], False
    try:
        source = _kept(opened, make_source(src, clock, active.participant, active.decoder))
        resampler = _resampler(cfg, source.rate_hz, rate, envelope.cfg.timeout_s)
        sinks, robot_sink = _open_sinks(cfg, robot, rate, opened)
        control = _kept(opened, ControlPort(parse_address(cfg["control"]["address"], "control.address"), clock)) \
            if (cfg.get("control") or {}).get("address") else None
        status = _kept(opened, StatusLine(robot=robot_sink)) if _status_wanted(cfg) else None
        ramp_steps = round(float(cfg.get("switch", {}).get("ramp_ms", 500)) / 1000 * rate)
        slot = _kept(opened, DecoderSlot(active, ramp_steps=ramp_steps))
        recorder = _recorder(cfg, uri, active.participant, rate, source, clock)
        deadline = cfg.get("deadline_ms")
        server = ControlLoop(
            source=source, slot=slot, resampler=resampler, shaper=shaper, envelope=envelope, sinks=sinks, ranges=ranges,
            control=control, recorder=recorder, status=status,
            switch={"load": load, "alias": cfg.get("alias") or "production", "z_limit": limits[0],
                    "output_z_limit": limits[1]},
            duration_s=cfg.get("duration_s"), deadline_s=None if deadline is None else float(deadline) / 1000,
            realtime_priority=realtime_priority(cfg), rest_commands=rest_commands(cfg))
        if on_ready:
            on_ready(server)
        summary = _run(server, recorder, control, dict(cfg.get("record") or {}))
        ended = True
        return summary
    finally:
        close_all(opened, quiet=not ended)


def _guard_limits(cfg: dict) -> tuple[float, float]:
    """``envelope.guard``'s z limits: of the wrench (input) and of the decoder's twist (output)."""
    guard = dict(cfg["envelope"].get("guard", {}))
    return float(guard["z_limit"]), float(guard["output_z_limit"])


def _resampler(cfg: dict, source_hz: float, decoder_hz: float, timeout_s: float) -> Resampler:
    """``filter``: the source's rate to the decoder's. Lost samples are held for at most the
    envelope's timeout; a longer gap restarts the filter (:mod:`hhi_ml.live.resample`)."""
    f = dict(cfg.get("filter") or {})
    return Resampler(source_hz, decoder_hz, order=int(f.get("order", 4)), cutoff_hz=f.get("cutoff_hz"),
                     max_fill=max(1, int(round(timeout_s * source_hz))))


def _kept(opened: list, thing):
    """``thing``, listed among what :func:`close_all` closes (as soon as it is open: nothing leaks)."""
    opened.append(thing)
    return thing


def _open_sinks(cfg: dict, robot: DiffDriveRobot, rate: float, opened: list) -> tuple[list, RobotSink | None]:
    """The twist's destinations: a UDP robot (``sink.address``), a simulated one (``backend``), or both."""
    sinks = []
    if (cfg.get("sink") or {}).get("address"):
        sinks.append(_kept(opened, UdpSink(parse_address(cfg["sink"]["address"], "sink.address"))))
    robot_sink = None
    if cfg.get("backend"):
        from hhi_ml.robot.backends import make_backend

        options = dict(cfg["backend"])
        robot_sink = RobotSink(make_backend(options.pop("name"), robot, **options), 1.0 / rate)
        sinks.append(robot_sink)
    return sinks, robot_sink


def _status_wanted(cfg: dict) -> bool:
    """``status``: true, false, or auto (a status line only where a person watches a terminal)."""
    status = cfg.get("status", "auto")
    return status is True or (status == "auto" and sys.stderr.isatty())


def _recorder(cfg: dict, uri: str, participant, rate: float, source, clock: Clock) -> SessionRecorder | None:
    """``record``: the session's recorder in a fresh directory (never over an earlier session), or None."""
    rec = dict(cfg.get("record") or {})
    if not rec.get("enabled", True):
        return None
    return SessionRecorder(fresh_dir(rec["dir"]), {
        "started": datetime.datetime.now().astimezone().isoformat(), "model": uri,
        "participant": participant, "decoder_rate_hz": rate, "source_rate_hz": source.rate_hz,
        "source": cfg["source"].get("kind"), "clock_offset_s": clock.offset, "config": cfg},
        flush_s=float(rec.get("flush_s", 2)), inputs=bool(rec.get("inputs", True)))


def _run(server, recorder: SessionRecorder | None, control, rec: dict) -> dict:
    """The loop's summary; the recording finished however the loop ended."""
    try:
        summary = server.run()
    except BaseException as exc:  # a second Ctrl-C, a bug: what was recorded is kept, and says so
        if recorder:
            with contextlib.suppress(Exception):  # the first error is the one to report
                recorder.finish({"failed": f"{type(exc).__name__}: {exc}", **server.counts})
        raise
    summary["control_address"] = None if control is None else list(control.address)
    if recorder:
        summary["session"] = str(recorder.finish(summary, rosbag=bool(rec.get("rosbag"))))
    return summary
