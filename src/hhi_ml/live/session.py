"""Every serving session on disk: inputs, commands (with states), events — Parquet, crash-safe.

``<dir>/`` holds, at the end of a session, written under temporary names and renamed:

- ``inputs.parquet``   every accepted input sample: seq, t_source, t_recv, status, gap, Fx…Tz
- ``commands.parquet`` one row per decoder-rate sample and per watchdog tick: the decoder-rate
  input, the decoder's twist (``v_decoded``; before the shaper), the shaped and the sent twist,
  state, participant, latency; ``kind`` is ``sample`` (sent), ``skipped`` (superseded within a
  burst: decoded, not sent) or ``timer`` (sent while no sample came)
- ``events.parquet``   state changes, faults, guard episodes, control messages, switches
- ``session.json``     the configuration, the decoder(s), the clock offset, the summary
- ``rosbag/``          where asked: a ROS 2 bag (``geometry_msgs/WrenchStamped`` on ``/wrench``,
  ``geometry_msgs/TwistStamped`` on ``/cmd_vel``), for the tools a robotics lab already uses

While it runs, rows are written every ``flush_s`` seconds as chunk files under ``.chunks/`` by a
background thread (each chunk atomically), so a crash loses at most the last few seconds;
:func:`read_session` reads a crashed session's chunks as well as a finished session's files.
"""

from __future__ import annotations

import json
import queue
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from hhi_ml.errors import HhiError
from hhi_ml.io_utils import atomic_path, write_text_atomic
from hhi_ml.live.batch import CHANNELS

_F, _I, _S = pa.float64(), pa.int64(), pa.string()
SCHEMAS = {
    "inputs": pa.schema([("seq", _I), ("t_source", _F), ("t_recv", _F), ("status", pa.int8()), ("gap", _I),
                         *[(c, _F) for c in CHANNELS]]),
    "commands": pa.schema([("kind", _S), ("seq", _I), ("t", _F), ("t_recv", _F), ("t_source", _F),
                           *[(c, _F) for c in CHANNELS], ("v_decoded", _F), ("omega_decoded", _F),
                           ("v_shaped", _F), ("omega_shaped", _F), ("v", _F), ("omega", _F), ("state", _S),
                           ("participant", _S), ("latency_ms", _F), ("missed", pa.bool_())]),
    "events": pa.schema([("t", _F), ("kind", _S), ("detail", _S)]),
}
COMMAND_COLUMNS = tuple(SCHEMAS["commands"].names)
SLICE = 64  # rows (or input batches) per conversion call in the writer thread
TABLES = tuple(SCHEMAS)


class SessionRecorder:
    def __init__(self, directory: str | Path, meta: dict, *, flush_s: float = 2.0, inputs: bool = True):
        self.directory = Path(directory)
        if (self.directory / "session.json").exists():
            raise HhiError(f"record.dir={self.directory}: a finished session is already there; choose another")
        self.chunks = self.directory / ".chunks"
        self.chunks.mkdir(parents=True, exist_ok=True)
        self.meta, self.flush_s, self.keep_inputs = dict(meta), float(flush_s), bool(inputs)
        write_text_atomic(json.dumps({**self.meta, "finished": False}, indent=2, default=str),
                          self.chunks / "session.json")
        self._buffers = {"inputs": [], "commands": [], "events": []}
        self._n = 0
        self._next_flush = time.monotonic() + self.flush_s
        self._queue: queue.Queue = queue.Queue()
        self._error: Exception | None = None
        self._writer = threading.Thread(target=self._write_loop, name="hhi-ml-session", daemon=True)
        self._writer.start()

    # -- from the loop (cheap: appends) -------------------------------------------------
    def inputs(self, batch) -> None:
        if self.keep_inputs and len(batch):
            self._buffers["inputs"].append(batch)

    def command(self, row: tuple) -> None:
        self._buffers["commands"].append(row)

    def event(self, t: float, kind: str, detail: str = "") -> None:
        # text from the network (a control message) may hold what UTF-8 cannot (a lone surrogate),
        # which would fail the whole chunk's Parquet write: such characters are escaped instead
        self._buffers["events"].append((t, _utf8(str(kind)), _utf8(str(detail))))

    def maybe_flush(self, now: float) -> None:
        if now >= self._next_flush:
            self.flush()
            self._next_flush = now + self.flush_s

    def flush(self) -> None:
        """Hand the rows so far to the writer thread (the loop does not wait for the disk)."""
        buffers, self._buffers = self._buffers, {"inputs": [], "commands": [], "events": []}
        if any(buffers.values()):
            self._queue.put((self._n, buffers))
            self._n += 1

    # -- the writer thread ----------------------------------------------------------------
    def _write_loop(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                self._write_chunk(*item)
            except Exception as exc:  # a full disk must not take the robot down; finish() reports it
                self._error = exc

    def _write_chunk(self, n: int, buffers: dict) -> None:
        # Arrow tables straight from the rows, no pandas: this thread shares the GIL with the
        # loop, and a pandas frame of tuples (or a concatenation of a thousand small batches)
        # held it for milliseconds in one call — a late command every chunk. A few dozen rows
        # per call hold it for microseconds, and the Parquet write itself releases it.
        tables = {}
        for table in ("commands", "events"):
            rows = buffers[table]
            if rows:
                schema = SCHEMAS[table]
                parts = [[pa.array(c, type=f.type) for c, f in zip(zip(*rows[i:i + SLICE]), schema)]
                         for i in range(0, len(rows), SLICE)]  # in slices: each call short
                tables[table] = pa.Table.from_batches([pa.record_batch(p, schema=schema) for p in parts])
        if buffers["inputs"]:
            columns = _concatenate(buffers["inputs"])
            schema = SCHEMAS["inputs"]
            tables["inputs"] = pa.Table.from_arrays([pa.array(columns[f.name], type=f.type) for f in schema],
                                                    schema=schema)
        for table, data in tables.items():
            with atomic_path(self.chunks / f"{table}-{n:06d}.parquet") as tmp:
                pq.write_table(data, tmp)

    # -- the end --------------------------------------------------------------------------
    def finish(self, summary: dict, rosbag: bool = False) -> Path:
        """Write the last rows, merge the chunks into the session's files, write session.json."""
        self.flush()
        self._queue.put(None)
        self._writer.join()
        if self._error is not None:
            raise HhiError(f"record.dir={self.directory}: writing the session failed ({self._error}); the chunks "
                           f"written so far are in {self.chunks}")
        for table in TABLES:
            parts = sorted(self.chunks.glob(f"{table}-*.parquet"))
            with atomic_path(self.directory / f"{table}.parquet") as tmp:
                with pq.ParquetWriter(tmp, SCHEMAS[table]) as writer:
                    for part in parts:  # one chunk at a time: an hour at 7 kHz need not fit in memory
                        writer.write_table(pq.read_table(part, schema=SCHEMAS[table]))
        if rosbag:
            from hhi_ml.live.bag_writer import write_rosbag

            write_rosbag(self.directory, float(self.meta.get("clock_offset_s", 0.0)))
        write_text_atomic(json.dumps({**self.meta, "finished": True, "summary": summary}, indent=2, default=str),
                          self.directory / "session.json")
        shutil.rmtree(self.chunks, ignore_errors=True)
        return self.directory


def _utf8(text: str) -> str:
    try:
        text.encode("utf-8")
        return text
    except UnicodeEncodeError:
        return text.encode("utf-8", "backslashreplace").decode("utf-8")


def _concatenate(batches: list) -> dict[str, np.ndarray]:
    """The batches' columns, concatenated SLICE batches at a time: a thousand small arrays in one
    ``np.concatenate`` hold the GIL for a millisecond, sixty-four for a few tens of microseconds."""
    fields = {"seq": [], "t_source": [], "t_recv": [], "status": [], "gap": [], "wrench": []}
    for i in range(0, len(batches), SLICE):
        part = batches[i:i + SLICE]
        for name, pieces in fields.items():
            pieces.append(np.concatenate([getattr(b, name) for b in part]))
    out = {name: np.concatenate(pieces) for name, pieces in fields.items()}
    wrench = out.pop("wrench")
    out.update((c, np.ascontiguousarray(wrench[:, i])) for i, c in enumerate(CHANNELS))
    return out


def read_meta(path: str | Path) -> dict:
    """A session's ``session.json`` (a crashed one's, as written when it started)."""
    path = Path(path)
    for candidate in (path / "session.json", path / ".chunks" / "session.json"):
        if candidate.is_file():
            return json.loads(candidate.read_text())
    raise HhiError(f"{path}: not a recorded session (no session.json)")


def read_session(path: str | Path, table: str = "commands") -> pd.DataFrame:
    """A recorded session's ``commands`` (default), ``inputs`` or ``events``, finished or crashed.

    The commands come as one trial (``block`` 0, ``trial`` 0, ``time`` in s from the first
    command; ``participant`` is whose decoder served each row) so playback can take them as it
    takes a dataset's trial: the sent
    twist is ``v``/``omega`` (rows with ``kind != "skipped"``), the decoder-rate wrench that
    produced it ``Fx…Tz`` (rows with ``kind != "timer"``).
    """
    path = Path(path)
    if table not in TABLES:
        raise HhiError(f"table={table!r}: expected one of {', '.join(TABLES)}")
    final = path / f"{table}.parquet"
    if final.is_file():
        frame = pq.read_table(final).to_pandas()
    else:
        parts = sorted((path / ".chunks").glob(f"{table}-*.parquet"))
        if not parts and not (path / ".chunks").is_dir():
            raise HhiError(f"{path}: not a recorded session (no {table}.parquet, no .chunks/)")
        frame = pd.concat([pq.read_table(p).to_pandas() for p in parts], ignore_index=True) if parts else \
            SCHEMAS[table].empty_table().to_pandas()
    if table == "commands" and len(frame):
        frame.insert(0, "block", 0)
        frame.insert(1, "trial", 0)
        frame.insert(2, "time", frame["t"] - frame["t"].iloc[0])
    return frame.reset_index(drop=True)
