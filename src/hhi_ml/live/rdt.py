"""ATI Net F/T Raw Data Transfer (RDT): the bytes on the wire, and nothing else.

Pure functions and a sequence tracker, so every rule is testable against hand-packed bytes;
the sockets are in :mod:`hhi_ml.live.netft`. All integers are big-endian (network order).

- Request (client → sensor UDP port 49152), 8 bytes: ``uint16 header = 0x1234``, ``uint16
  command`` (0 stop, 2 start real-time streaming, 0x42 set software bias), ``uint32 sample
  count`` (0 = endless).
- Record (sensor → client), 36 bytes: ``uint32 rdt_sequence`` (counts RDT records of this
  stream), ``uint32 ft_sequence`` (the sensor's internal sample number: it advances by the
  internal rate / RDT rate per record, 7 at 1 kHz on a 7 kHz box), ``uint32 status``, six
  ``int32`` counts (Fx Fy Fz Tx Ty Tz). Force = counts / counts-per-force.
- Calibration (TCP port 49151): the 20-byte command ``READCALINFO`` (byte 0 = 1, then zeros)
  answered by 24 bytes ``uint16 0x1234, uint8 force units, uint8 torque units, uint32
  counts-per-force, uint32 counts-per-torque, uint16 scale factors[6]``; or the sensor's web
  page ``/netftapi2.xml`` with ``<cfgcpf>`` and ``<cfgcpt>``.
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass

import numpy as np

from hhi_ml.errors import HhiError
from hhi_ml.live.sequence import StreamTracker

HEADER = 0x1234
RDT_PORT, CALIBRATION_PORT = 49152, 49151
CMD_STOP, CMD_START_REALTIME, CMD_SET_BIAS = 0x0000, 0x0002, 0x0042
REQUEST = struct.Struct(">HHI")
RECORD = struct.Struct(">III6i")
RECORD_SIZE = RECORD.size  # 36
READCALINFO = 1
CALINFO_REQUEST_SIZE = 20
CALINFO = struct.Struct(">HBBII6H")  # 24 bytes
STATUS_HEALTHY = 0x00000000
STATUS_MONITOR_WARNING = 0x80010000  # a monitor condition tripped: reported, not a fault
FORCE_UNITS = {1: "lbf", 2: "N", 3: "klbf", 4: "kN", 5: "kgf", 6: "gf"}
TORQUE_UNITS = {1: "lbf-in", 2: "lbf-ft", 3: "N-m", 4: "N-mm", 5: "kgf-cm", 6: "kN-m"}


def request(command: int, count: int = 0) -> bytes:
    """The 8-byte RDT request."""
    return REQUEST.pack(HEADER, command, count)


def parse_request(data: bytes) -> tuple[int, int] | None:
    """(command, count) of an RDT request, or None if it is not one (the emulator's side)."""
    if len(data) != REQUEST.size:
        return None
    header, command, count = REQUEST.unpack(data)
    return (command, count) if header == HEADER else None


def record(rdt_sequence: int, ft_sequence: int, status: int, counts) -> bytes:
    """A 36-byte RDT record (sequence numbers wrap at 2³²; counts saturate at int32)."""
    c = np.clip(np.rint(np.asarray(counts, dtype=np.float64)), -2**31, 2**31 - 1).astype(np.int64)
    return RECORD.pack(rdt_sequence & 0xFFFFFFFF, ft_sequence & 0xFFFFFFFF, status & 0xFFFFFFFF, *c.tolist())


def parse_record(data: bytes) -> tuple[int, int, int, tuple[int, ...]] | None:
    """(rdt_sequence, ft_sequence, status, counts) or None for a datagram of the wrong size."""
    if len(data) != RECORD_SIZE:
        return None
    rdt, ft, status, *counts = RECORD.unpack(data)
    return rdt, ft, status, tuple(counts)


def seq_step(new: int, old: int) -> int:
    """``new − old`` of two wrapping uint32 counters, as a signed 32-bit difference."""
    return ((int(new) - int(old) + 2**31) & 0xFFFFFFFF) - 2**31


class SequenceTracker:
    """Accept or drop records by their two counters (the rules: :class:`~hhi_ml.live.sequence.StreamTracker`).

    ``rdt_sequence`` orders the records and counts the lost ones (a step of n > 1 is n − 1
    records lost); ``ft_sequence`` advances by the sensor's internal/RDT rate ratio, so it only
    tells a record that did not advance (a duplicate) from one whose sensor began counting again
    (it went back while rdt went on: a reboot). A re-requested stream starts again at rdt 1:
    behind the last record but never lost, so a new stream, not a reorder — also after a short
    stream. ``index`` is the unwrapped position of the last record used (the time base).
    """

    def __init__(self, rate_hz: float | None = None):
        self.stream = StreamTracker(rate_hz)
        self.counts, self.events = self.stream.counts, self.stream.events
        self.last_rdt: int | None = None
        self.last_ft: int | None = None

    @property
    def index(self) -> int:
        return self.stream.index

    def accept(self, rdt: int, ft: int, t_recv: float = math.nan) -> int:
        """1 + records lost before this one, 0 if it is to be dropped, or :data:`~hhi_ml.live.batch.RESTART`."""
        if self.last_rdt is None:
            step = self.stream.accept(1, t_recv)
        else:
            rdt_step, ft_step = seq_step(rdt, self.last_rdt), seq_step(ft, self.last_ft)
            if rdt_step >= 1 and ft_step < 0:  # the sensor's sample counter began again
                self.counts["received"] += 1
                step = self.stream.restart(t_recv, self._describe(rdt, ft))
            elif rdt_step >= 1 and ft_step == 0:
                step = self.stream.accept(0, t_recv)  # a record that did not advance: a duplicate
            else:
                step = self.stream.accept(rdt_step, t_recv, lambda: self._describe(rdt, ft))
        if step:
            self.last_rdt, self.last_ft = rdt, ft
        return step

    def _describe(self, rdt: int, ft: int) -> str:
        return f"rdt_sequence {self.last_rdt} → {rdt}, ft_sequence {self.last_ft} → {ft}"


def classify_status(status: int) -> str:
    """``healthy`` (0), ``warning`` (0x80010000, a monitor condition), else ``fault``."""
    if status == STATUS_HEALTHY:
        return "healthy"
    return "warning" if status == STATUS_MONITOR_WARNING else "fault"


def calinfo_request() -> bytes:
    return bytes([READCALINFO]) + bytes(CALINFO_REQUEST_SIZE - 1)


@dataclass(frozen=True)
class Calibration:
    counts_per_force: float
    counts_per_torque: float
    force_units: str = "N"
    torque_units: str = "N-m"

    def scale(self) -> np.ndarray:
        """Divisors for the six counts."""
        return np.array([self.counts_per_force] * 3 + [self.counts_per_torque] * 3, dtype=np.float64)

    def check_units(self, where: str) -> "Calibration":
        """Decoders learn from N and N·m: another unit would scale every input wrongly."""
        if self.force_units != "N" or self.torque_units != "N-m":
            raise HhiError(f"{where}: the sensor reports {self.force_units} and {self.torque_units}; expected N and "
                           f"N-m (set the Net F/T's units on its web page, Settings → Units)")
        if self.counts_per_force <= 0 or self.counts_per_torque <= 0:
            raise HhiError(f"{where}: counts per force/torque {self.counts_per_force}/{self.counts_per_torque}; "
                           f"expected positive numbers")
        return self


def calinfo_response(cal: Calibration) -> bytes:
    """The 24-byte READCALINFO answer (the emulator's side)."""
    fu = {v: k for k, v in FORCE_UNITS.items()}[cal.force_units]
    tu = {v: k for k, v in TORQUE_UNITS.items()}[cal.torque_units]
    return CALINFO.pack(HEADER, fu, tu, int(cal.counts_per_force), int(cal.counts_per_torque), *([1] * 6))


def parse_calinfo(data: bytes, where: str) -> Calibration:
    if len(data) != CALINFO.size:
        raise HhiError(f"{where}: READCALINFO answer of {len(data)} bytes, expected {CALINFO.size}")
    header, fu, tu, cpf, cpt, *_ = CALINFO.unpack(data)
    if header != HEADER:
        raise HhiError(f"{where}: READCALINFO answer starts with 0x{header:04x}, expected 0x{HEADER:04x}")
    return Calibration(float(cpf), float(cpt), FORCE_UNITS.get(fu, f"unit {fu}"), TORQUE_UNITS.get(tu, f"unit {tu}"))


_XML_UNITS = {"N": "N", "Nm": "N-m", "N-m": "N-m", "N·m": "N-m", "lbf": "lbf", "lbf-in": "lbf-in", "kN": "kN",
              "N-mm": "N-mm"}


def unit_name(text) -> str:
    """A unit as the sensor names it (``Nm`` and ``N·m`` are ``N-m``)."""
    return _XML_UNITS.get(str(text).strip(), str(text).strip())


def parse_calibration_xml(text: str, where: str) -> Calibration:
    """Counts per force/torque (and units, where given) from the sensor's ``netftapi2.xml``."""
    def tag(name):
        found = re.search(rf"<{name}>\s*([^<]*?)\s*</{name}>", text)
        return found.group(1) if found else None

    cpf, cpt = tag("cfgcpf"), tag("cfgcpt")
    try:
        cal = Calibration(float(cpf), float(cpt))
    except (TypeError, ValueError):
        raise HhiError(f"{where}: no numeric <cfgcpf>/<cfgcpt> in the calibration page") from None
    fu, tu = tag("scfgfu"), tag("scfgtu")  # unit names; absent on some firmware
    return Calibration(cal.counts_per_force, cal.counts_per_torque,
                       _XML_UNITS.get(fu, fu) if fu else "N", _XML_UNITS.get(tu, tu) if tu else "N-m")
