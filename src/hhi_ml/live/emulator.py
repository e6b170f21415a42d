"""An emulated Net F/T on 127.0.0.1: RDT over UDP, READCALINFO over TCP, the calibration page
over HTTP — for the tests, the benchmark, and a dry run of ``serve`` without a sensor::

    python -m hhi_ml.live.emulator --dataset data/sim --participant P01 --rate 1000 --port 49152

It streams a wrench (a dataset trial, resampled to ``rate_hz``) once a client sends the start
request, and stops on the stop request. Like the real sensor it serves one client: another
client's start request is ignored while one is streaming. ``script`` injects faults by record
index: ``drop``, ``duplicate``, ``reorder`` (swap with the next), ``garbage`` (a 20-byte
datagram), ``status`` (a status word), ``value`` (channel, value in N or N·m), ``pause``
(seconds of silence), ``burst`` (hold n records and send them at once), ``restart`` (both
counters begin again at 1, as after a reboot); ``ignore_starts`` ignores that many start
requests (a busy sensor). ``force_units``/``torque_units`` are what READCALINFO and the page
report (a box set to lbf). Like a Net F/T, its TCP command port is the RDT port − 1 when that
is free (49151 for 49152), so ``source.calibration_port: null`` finds it.
"""

from __future__ import annotations

import argparse
import http.server
import socket
import threading
import time

import numpy as np

from hhi_ml.live import rdt


def resample_trial(frame, rate_hz: float, columns=("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")) -> np.ndarray:
    """A trial's wrench, linearly interpolated to ``rate_hz`` (n, 6)."""
    t = frame["time"].to_numpy(np.float64)
    t = t - t[0]
    grid = np.arange(0.0, t[-1] + 1e-9, 1.0 / rate_hz)
    return np.column_stack([np.interp(grid, t, frame[c].to_numpy(np.float64)) for c in columns])


class RdtEmulator:
    def __init__(self, wrench: np.ndarray, rate_hz: float, *, counts_per_force: float = 1e6,
                 counts_per_torque: float = 1e6, ft_step: int = 1, script: dict | None = None,
                 ignore_starts: int = 0, loop: bool = False, host: str = "127.0.0.1", port: int = 0,
                 start_rdt: int = 0, start_ft: int = 0, force_units: str = "N", torque_units: str = "N-m"):
        self.wrench, self.rate_hz = np.asarray(wrench, dtype=np.float64), float(rate_hz)
        self.cal = rdt.Calibration(counts_per_force, counts_per_torque, force_units, torque_units)
        self.ft_step, self.script, self.ignore_starts, self.loop = int(ft_step), dict(script or {}), ignore_starts, loop
        self.start_rdt, self.start_ft = start_rdt, start_ft
        self.udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.udp.bind((host, port))
        self.address = self.udp.getsockname()
        self.tcp = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.tcp.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:  # the Net F/T's layout: commands on the RDT port − 1
            self.tcp.bind((host, self.address[1] - 1))
        except OSError:
            self.tcp.bind((host, 0))
        self.tcp.listen(4)
        self.tcp_address = self.tcp.getsockname()
        self.http = http.server.ThreadingHTTPServer((host, 0), self._page_handler())
        self.http_address = self.http.server_address
        self.commands: list[tuple[int, tuple]] = []  # (command, client) as received
        self.sent = 0
        self._base = 0  # records before the last ``restart``: the counters count from there
        self._burst_left = 0
        self.client = None
        self._streaming = threading.Event()
        self._running = True
        self._threads = [threading.Thread(target=f, daemon=True, name=f"rdt-emulator-{f.__name__}")
                         for f in (self._serve_udp, self._serve_tcp, self._stream, self.http.serve_forever)]

    # -- life -----------------------------------------------------------------------------
    def __enter__(self) -> "RdtEmulator":
        for t in self._threads:
            t.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._running = False
        self._streaming.set()
        self.http.shutdown()
        for sock in (self.udp, self.tcp):
            try:
                sock.close()
            except OSError:
                pass
        self.http.server_close()
        for t in self._threads:
            t.join(timeout=2)

    @property
    def done(self) -> bool:
        return self.sent >= len(self.wrench) and not self.loop

    def wait_done(self, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not self.done and time.monotonic() < deadline:
            time.sleep(0.01)
        return self.done

    # -- protocol -------------------------------------------------------------------------
    def _serve_udp(self) -> None:
        self.udp.settimeout(0.05)
        while self._running:
            try:
                data, peer = self.udp.recvfrom(64)
            except (socket.timeout, OSError):
                continue
            parsed = rdt.parse_request(data)
            if parsed is None:
                continue
            command, _count = parsed
            self.commands.append((command, peer))
            if command == rdt.CMD_START_REALTIME:
                if self.ignore_starts > 0:
                    self.ignore_starts -= 1
                elif self.client is None or self.client == peer or not self._streaming.is_set():
                    self.client = peer
                    self._streaming.set()
            elif command == rdt.CMD_STOP and peer == self.client:
                self._streaming.clear()
                self.client = None

    def _serve_tcp(self) -> None:
        self.tcp.settimeout(0.05)
        while self._running:
            try:
                conn, _ = self.tcp.accept()
            except (socket.timeout, OSError):
                continue
            with conn:
                conn.settimeout(1.0)
                try:
                    data = conn.recv(rdt.CALINFO_REQUEST_SIZE)
                    if len(data) == rdt.CALINFO_REQUEST_SIZE and data[0] == rdt.READCALINFO:
                        conn.sendall(rdt.calinfo_response(self.cal))
                except OSError:
                    pass

    def _page_handler(self):
        emulator = self

        class Page(http.server.BaseHTTPRequestHandler):
            def log_message(self, *args):  # quiet
                pass

            def do_GET(self):
                if self.path != "/netftapi2.xml":
                    self.send_error(404)
                    return
                body = (f"<?xml version=\"1.0\"?><netftapi2><cfgcpf>{emulator.cal.counts_per_force:.0f}</cfgcpf>"
                        f"<cfgcpt>{emulator.cal.counts_per_torque:.0f}</cfgcpt><scfgfu>{emulator.cal.force_units}</scfgfu>"
                        f"<scfgtu>{emulator.cal.torque_units}</scfgtu><comrdtrate>{emulator.rate_hz:.0f}</comrdtrate></netftapi2>").encode()
                self.send_response(200)
                self.send_header("Content-Type", "text/xml")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

        return Page

    def record_bytes(self, i: int, status: int = 0, wrench=None) -> bytes:
        counts = (self.wrench[i % len(self.wrench)] if wrench is None else np.asarray(wrench)) * self.cal.scale()
        i -= self._base
        return rdt.record(self.start_rdt + i + 1, self.start_ft + (i + 1) * self.ft_step, status, counts)

    def _stream(self) -> None:
        period = 1.0 / self.rate_hz
        held: list[bytes] = []
        i, due = 0, None
        while self._running:
            if not self._streaming.wait(0.05):
                continue
            if self.done:
                time.sleep(0.01)
                continue
            now = time.monotonic()
            due = now if due is None else due
            if now < due:
                time.sleep(due - now)
                continue
            action = self.script.get(i, ())
            kind = action[0] if action else None
            if kind == "restart":  # a rebooted sensor: both counters begin again
                self._base, self.start_rdt, self.start_ft = i, 0, 0
            out = [] if kind == "drop" else [self.record_bytes(
                i, status=action[1] if kind == "status" else 0,
                wrench=None if kind != "value" else self._with(i, action[1], action[2]))]
            if kind == "duplicate":
                out.append(out[0])
            elif kind == "garbage":
                out = [b"\x00" * 20] + out
            elif kind == "reorder" and i + 1 < len(self.wrench):
                out = [self.record_bytes(i + 1), out[0]]
            if kind == "burst":
                held, out = held + out, []
                self._burst_left = int(action[1])
            elif held:
                self._burst_left -= 1
                if self._burst_left <= 0:
                    out, held = held + out, []
                else:
                    held, out = held + out, []
            for data in out:
                try:
                    self.udp.sendto(data, self.client)
                except (OSError, TypeError):
                    pass
            i += 2 if kind == "reorder" else 1  # a looping stream replays its rows, its sequence counts on
            self.sent = i
            due += period * (2 if kind == "reorder" else 1)
            if kind == "pause":
                due += float(action[1])
            if now - due > 0.5:  # far behind (a stalled machine): do not flood, start again from now
                due = now

    def _with(self, i: int, channel: int, value: float) -> np.ndarray:
        row = self.wrench[i % len(self.wrench)].copy()
        row[channel] = value
        return row


def main(argv=None) -> None:
    from hhi_ml.dataset.io import read_participant

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--participant", default="P01")
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--port", type=int, default=rdt.RDT_PORT)
    args = parser.parse_args(argv)
    frame = read_participant(args.dataset, args.participant)
    first = frame.groupby(["block", "trial"], sort=False).ngroup() == 0
    with RdtEmulator(resample_trial(frame[first], args.rate), args.rate, port=args.port, loop=True) as emu:
        print(f"rdt={emu.address[0]}:{emu.address[1]} calibration_tcp={emu.tcp_address[1]} "
              f"calibration_http={emu.http_address[1]} rate_hz={args.rate:g} (Ctrl-C ends)", flush=True)
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()
