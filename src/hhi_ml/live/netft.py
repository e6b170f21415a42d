"""``source=netft``: an ATI Net F/T (or anything speaking its RDT protocol) over UDP.

The client asks the sensor's UDP port (49152) for endless real-time streaming, reads 36-byte
records, drops the wrong-sized, duplicated and reordered ones (counted), counts the lost ones
from the signed 32-bit step of ``rdt_sequence``, marks a restarted stream (``RESTART``: the
rules are :mod:`hhi_ml.live.sequence`'s), classifies the status word (0 healthy, 0x80010000 a
monitor warning, anything else a fault) and scales counts to N and N·m with the
counts-per-force/torque of the config — whose units the sensor confirms — or of the sensor itself
(TCP READCALINFO on port 49151, or its ``netftapi2.xml`` page). Over the first 0.4 s it measures
the rate records arrive at and refuses another than ``source.rate_hz``
(:mod:`hhi_ml.live.arrival`). On close it sends the stop command.

A Net F/T streams to one client at a time: a second client's start request takes the stream
over or is ignored, depending on firmware. If no record arrives after the start request it is
sent again, 100 ms apart, a few times, and then the source fails with a message saying so.
"""

from __future__ import annotations

import select
import socket
import time
import urllib.request

import numpy as np

from hhi_ml.config import conf_values
from hhi_ml.errors import HhiError
from hhi_ml.live import rdt
from hhi_ml.live.arrival import ArrivalRate, measure
from hhi_ml.live.batch import FAULT, HEALTHY, WARNING, Batch, channel_map, gap_of, place
from hhi_ml.live.net import Clock, Receiver, format_address

_STATUS = {"healthy": HEALTHY, "warning": WARNING, "fault": FAULT}


def read_calibration_tcp(host: str, port: int = rdt.CALIBRATION_PORT, timeout_s: float = 2.0,
                         why: str = "source.calibration=tcp") -> rdt.Calibration:
    """Counts per force/torque and units from the sensor's TCP command port (READCALINFO)."""
    where = f"{why} ({host}:{port})"
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.sendall(rdt.calinfo_request())
            data = b""
            deadline = time.monotonic() + timeout_s
            while len(data) < rdt.CALINFO.size and time.monotonic() < deadline:
                chunk = sock.recv(rdt.CALINFO.size - len(data))
                if not chunk:
                    break
                data += chunk
    except OSError as exc:
        raise HhiError(f"{where}: cannot read the calibration ({exc.strerror or exc})") from None
    return rdt.parse_calinfo(data, where)


def read_calibration_xml(host: str, port: int = 80, timeout_s: float = 2.0) -> rdt.Calibration:
    """Counts per force/torque from the sensor's web page ``/netftapi2.xml``."""
    url = f"http://{host}:{port}/netftapi2.xml"
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as response:  # noqa: S310 (the sensor's own page)
            text = response.read(1 << 20).decode("utf-8", "replace")
    except OSError as exc:
        raise HhiError(f"source.calibration=xml ({url}): cannot read the calibration page ({exc})") from None
    return rdt.parse_calibration_xml(text, f"source.calibration=xml ({url})")


def calibration_port(src: dict, address: tuple[str, int]) -> int:
    """``source.calibration_port``, or (null) the RDT port − 1: 49151 beside a Net F/T's 49152."""
    port = src.get("calibration_port")
    return int(port) if port is not None else address[1] - 1


def config_calibration(src: dict, address: tuple[str, int], timeout_s: float = 2.0) -> rdt.Calibration:
    """``source.calibration=config``: the counts and units the config states, confirmed by the
    sensor's own READCALINFO answer — a box set to lbf reads 4.45× too strong under counts per N.
    A sensor that cannot be asked is refused too (fail safe), unless ``source.units_trusted``."""
    stated = rdt.Calibration(float(src["counts_per_force"]), float(src["counts_per_torque"]),
                             rdt.unit_name(src.get("force_units", "N")), rdt.unit_name(src.get("torque_units", "N-m")))
    if src.get("units_trusted"):
        return stated
    port = calibration_port(src, address)
    try:
        told = read_calibration_tcp(address[0], port, timeout_s, why="source.calibration=config, asking the units")
    except HhiError as exc:
        raise HhiError(f"{exc}; the stated units are not used unconfirmed: set source.calibration_port, or "
                       f"source.units_trusted=true for a device that cannot be asked") from None
    if (told.force_units, told.torque_units) != (stated.force_units, stated.torque_units):
        raise HhiError(f"source.force_units={stated.force_units} source.torque_units={stated.torque_units}, but the "
                       f"sensor at {address[0]}:{port} reports {told.force_units} and {told.torque_units}: set its units "
                       f"on its web page (Settings → Units) to N and N-m, as the decoders learnt")
    for name, mine, its in (("counts_per_force", stated.counts_per_force, told.counts_per_force),
                            ("counts_per_torque", stated.counts_per_torque, told.counts_per_torque)):
        if abs(mine - its) > 1e-6 * abs(its):
            raise HhiError(f"source.{name}={mine:g}, but the sensor at {address[0]}:{port} reports {its:g}: "
                           f"use source.calibration=tcp to take the sensor's, or correct source.{name}")
    return stated


# Built outside serve too (tests, benchmarks): its defaults are conf/source/netft.yaml's, not a copy.
_YAML = conf_values("source/netft.yaml")


class NetFTSource:
    kind = "netft"

    def __init__(self, address: tuple[str, int], rate_hz: float, calibration: rdt.Calibration, channels,
                 clock: Clock, *, start_attempts: int = _YAML["start_attempts"], retry_s: float = _YAML["retry_ms"] / 1000,
                 bias_on_start: bool = _YAML["bias_on_start"], restart_after_s: float = 1.0,
                 rate_tolerance: float = _YAML["rate_tolerance"]):
        if not rate_hz > 0:
            raise HhiError(f"source.rate_hz={rate_hz}: expected the sensor's RDT output rate in Hz (> 0)")
        self.address, self.rate_hz, self.clock = address, float(rate_hz), clock
        self.scale = calibration.check_units(f"source.address={format_address(address)}").scale()
        self.targets, self.signs = channel_map(channels, "source.channels")
        if len(self.targets) != 6 or (self.targets[:3] > 2).any() or (self.targets[3:] < 3).any():
            raise HhiError(f"source.channels={list(channels)}: the Net F/T sends Fx Fy Fz Tx Ty Tz; map its three "
                           f"forces to forces and its three torques to torques")
        # mounted as calibrated (the default map): the scaled counts are the wrench, no placing
        self._plain = bool((self.targets == np.arange(6)).all() and (self.signs == 1.0).all())
        self.start_attempts, self.retry_s = int(start_attempts), float(retry_s)
        self.bias_on_start, self.restart_after_s = bool(bias_on_start), float(restart_after_s)
        self.tracker = rdt.SequenceTracker(self.rate_hz)
        self.events = self.tracker.events  # restarts, drained by the loop
        self.arrival = ArrivalRate(self.rate_hz, rate_tolerance, events=self.events)
        self.counts = {"wrong_size": 0, "warnings": 0, "faults": 0, "restart_requests": 0}
        self.last_status = 0
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.connect(address)  # only the sensor's datagrams; the route picks the interface
        except OSError as exc:
            self._sock.close()
            raise HhiError(f"source.address={format_address(address)}: {exc.strerror or exc}") from None
        self._rx = Receiver(self._sock, clock)
        self._pending: list = []
        self._last_record = -1.0
        self._t0_index: int | None = None

    # -- the stream's life --------------------------------------------------------------
    def _send(self, command: int) -> None:
        try:
            self._sock.send(rdt.request(command, 0))
        except OSError:  # unreachable for now: the retries and the watchdog deal with it
            pass

    def start(self) -> None:
        """Request streaming; retried ``start_attempts`` times ``retry_s`` apart until a record comes."""
        if self.bias_on_start:
            self._send(rdt.CMD_SET_BIAS)
        for _ in range(self.start_attempts):
            self._send(rdt.CMD_START_REALTIME)
            deadline = time.monotonic() + self.retry_s
            while (left := deadline - time.monotonic()) > 0 and select.select([self._sock], [], [], left)[0]:
                try:  # look, do not take: the loop reads the first record, at once
                    size = len(self._sock.recv(rdt.RECORD_SIZE + 1, socket.MSG_PEEK))
                except OSError:  # an ICMP "unreachable" from an earlier request
                    continue
                if size == rdt.RECORD_SIZE:
                    self._last_record = time.monotonic()
                    return
                self._pending += self._rx.read(1)  # not a record: the loop counts it
        raise HhiError(
            f"source.address={format_address(self.address)}: no RDT records after {self.start_attempts} start "
            f"requests {self.retry_s * 1000:.0f} ms apart. Is the sensor reachable and RDT enabled (its web page, "
            f"Communications)? A Net F/T streams to one client only: stop any other program reading it.")

    def idle(self, now: float) -> None:
        """Ask again when the stream has been silent for ``restart_after_s`` (a rebooted sensor
        forgets its client); the watchdog has stopped the robot long before."""
        if self._last_record >= 0 and now - self._last_record > self.restart_after_s:
            self._send(rdt.CMD_START_REALTIME)
            self.counts["restart_requests"] += 1
            self.tracker.stream.expect_restart()  # its answer begins a new stream at rdt_sequence 1
            self._last_record = now

    def close(self) -> None:
        if self._sock.fileno() >= 0:
            self._send(rdt.CMD_STOP)
            self._rx.close()

    # -- reading ------------------------------------------------------------------------
    def fileno(self) -> int:
        return self._rx.fileno()

    def read(self, limit: int = 512) -> Batch:
        datagrams, self._pending = self._pending + self._rx.read(limit), []
        rows, counts = [], []
        for data, _peer, t_recv in datagrams:
            parsed = rdt.parse_record(data)
            if parsed is None:
                self.counts["wrong_size"] += 1
                continue
            rdt_seq, ft_seq, status, raw = parsed
            step = self.tracker.accept(rdt_seq, ft_seq, t_recv)
            if not step:
                continue
            measure(self.arrival, t_recv, step)
            kind = _STATUS[rdt.classify_status(status)]
            if kind != HEALTHY:
                self.counts["warnings" if kind == WARNING else "faults"] += 1
                self.last_status = status
            if self._t0_index is None:
                self._t0_index = self.tracker.index
            t_source = (self.tracker.index - self._t0_index) / self.rate_hz
            rows.append((ft_seq, t_source, t_recv, kind, gap_of(step)))
            counts.append(raw)
            self._last_record = t_recv
        if not rows:
            return Batch.empty()
        wrench = np.asarray(counts, dtype=np.float64) / self.scale
        return Batch.of(rows, wrench if self._plain else place(wrench, self.targets, self.signs))

    @property
    def stats(self) -> dict:
        return {**self.tracker.counts, **self.counts, **self.arrival.stats, "last_status": f"0x{self.last_status:08x}"}
