"""Import formats by name: ``hhi-ml import format=<name>``.

Each entry is a :class:`~hhi_ml.importers.base.Reader`; a format's module is imported only when
that format is asked for, so an optional dependency (``rosbags``) is not needed for the others.
"""

from __future__ import annotations

import importlib

from hhi_ml.errors import HhiError
from hhi_ml.importers.base import Reader

#: format name → "module:attribute" of its Reader (imported lazily), always the module that defines
#: it, never a re-export (a reader reached through another module ties the two into a circle).
#: ``motive_daq`` and ``rosbag`` are importers/motive_daq.py (with motive.py, daq.py, session.py) and
#: importers/rosbag.py: each defines a module-level ``READER`` with ``read(input, options) -> list[RawBlock]``.
FORMATS: dict[str, str] = {
    "thesis": "hhi_ml.importers.thesis:READER",
    "wrench_pose_csv": "hhi_ml.importers.wrench_pose_csv:READER",
    "motive_daq": "hhi_ml.importers.motive_daq:READER",
    "rosbag": "hhi_ml.importers.rosbag:READER",
}


def get_reader(name: str) -> Reader:
    if name not in FORMATS:
        raise HhiError(f"format={name!r}: unknown import format (expected one of {', '.join(FORMATS)})")
    module, attribute = FORMATS[name].split(":")
    try:
        return getattr(importlib.import_module(module), attribute)
    except ModuleNotFoundError as exc:
        raise HhiError(f"format={name}: its reader is not available ({exc})") from None
