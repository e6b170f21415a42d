"""Participant and block read from a file or folder name, as the lab named its recordings.

Every reader that pairs files by name (``motive_daq``, ``rosbag``) asks these, after
``session.yaml``: ``P03_block2.csv``, ``Part3_Block2_forces`` and ``Participant 3/block-02`` all
name participant P03's block 2.
"""

from __future__ import annotations

import re


def participant_from_name(name: str) -> str | None:
    """'P03_block2.csv' → 'P03', 'Part3_Block2' → 'P03', 'Participant 6 …' → 'P06'."""
    match = re.search(r"(?:^|[^A-Za-z])P(?:art(?:icipant)?)?[ _-]?(\d{1,3})(?!\d)", name, re.IGNORECASE)
    return f"P{int(match.group(1)):02d}" if match else None


def block_from_name(name: str) -> int | None:
    """'P03_block2.csv', 'Part3_Block2', 'block-02' → the block number."""
    match = re.search(r"block[ _-]?(\d+)", name, re.IGNORECASE)
    return int(match.group(1)) if match else None
