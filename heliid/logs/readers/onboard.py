"""Reader for heliid's own onboard SD-card log (spec: logs_schema/onboard-format.md)."""

from __future__ import annotations

import os

from heliid.logs.onboard import read_onboard
from heliid.logs.raw import RawLog

__all__ = ["read_onboard_raw"]


def read_onboard_raw(path: str | os.PathLike, verify_crc: bool = True) -> RawLog:
    """An onboard log as a RawLog: one stream per rate group, already in canonical names and units."""
    log = read_onboard(path, verify_crc=verify_crc)
    meta = dict(log.meta)
    meta.update(
        {
            "vehicle": log.vehicle,
            "onboard_version": log.version,
            "block_size": log.block_size,
            "rates_hz": log.rates_hz,
            "units": log.units,
        }
    )
    return RawLog(
        format="onboard",
        streams=log.tables,
        params=log.params,
        meta=meta,
        segments=log.segments,
        warnings=list(log.warnings),
        bytes_read=log.bytes_read,
    )
