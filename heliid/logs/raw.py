"""RawLog: what every format reader returns before mapping to canonical channels.

Readers (onboard, CSV, MCAP, ULog, DataFlash) each turn bytes into a RawLog and do nothing else; the
mapping profiles in ``logs_schema/profiles/`` then turn source fields into canonical channels.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import pandas as pd


@dataclass
class RawLog:
    """A log as its source wrote it.

    Attributes
    ----------
    format : "onboard", "csv", "mcap", "ulog" or "dataflash".
    streams : stream name -> DataFrame with a ``time`` column in seconds (source clock) and the source's
        own field names and units. Multi-instance topics stay apart (``sensor_gyro.0``, ``IMU[1]``).
        A Mapping, not necessarily a dict: the ULog and DataFlash readers build each frame on first access.
    params : source parameters (name -> number or string).
    messages : logged text messages, each {"time": s, "level": str, "text": str}.
    meta : anything else the source says (vehicle type, firmware, start time, ...).
    segments : segments the source marks itself (flight modes, SIDS sweeps, ...), as in heliid.logs.flight.
    warnings : data-loss and quality warnings found while reading (one line each, with byte offsets).
    bytes_read : bytes of the file parsed successfully (for truncation reports).
    """

    format: str
    streams: Mapping[str, pd.DataFrame]
    params: dict[str, Any] = field(default_factory=dict)
    messages: list[dict[str, Any]] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)
    segments: list[dict[str, Any]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    bytes_read: int = 0
