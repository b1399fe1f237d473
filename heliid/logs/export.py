"""``export_mcap``: a flight folder as a self-describing MCAP file (for Foxglove and friends).

One JSON-schema channel per table (topic ``/TABLE``), one message per row, zstd chunks with CRCs; the
flight sidecar (meta, segments, quality) goes in a metadata record ``heliid.flight``. Floats are
written with Python's shortest round-trip ``repr``, so ``heliid import-log`` gives back the same
float64 values bit for bit (non-finite values are the strings "NaN", "Infinity", "-Infinity").
"""

from __future__ import annotations

import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from heliid import __version__
from heliid._io import atomic_write_bytes, to_json_text
from heliid.errors import HeliidError
from heliid.logs.flight import Flight, read_flight

__all__ = ["export_mcap"]

_NONFINITE = {math.inf: '"Infinity"', -math.inf: '"-Infinity"'}


def _json_values(values: np.ndarray) -> list[str]:
    kind = values.dtype.kind
    if kind == "b":
        return ["true" if v else "false" for v in values.tolist()]
    if kind in "iu":
        return [str(v) for v in values.tolist()]
    out = []
    for v in values.astype(np.float64).tolist():
        if v != v:
            out.append('"NaN"')
        elif v in _NONFINITE:
            out.append(_NONFINITE[v])
        else:
            out.append(repr(v))
    return out


def _schema_for(df) -> dict[str, Any]:
    props = {}
    for c in df.columns:
        kind = df[c].dtype.kind
        props[str(c)] = (
            {"type": "boolean"}
            if kind == "b"
            else {"type": "integer"}
            if kind in "iu"
            else {"type": ["number", "string"]}
        )
    return {"type": "object", "properties": props}


def export_mcap(flight: Flight | str | os.PathLike, path: str | os.PathLike, tables: list[str] | None = None) -> Path:
    """Write a flight (a Flight or a flight folder path) to ``path`` as MCAP, atomically."""
    from mcap.well_known import MessageEncoding, SchemaEncoding
    from mcap.writer import CompressionType, Writer

    from heliid.logs.schema import channels

    if not isinstance(flight, Flight):
        flight = read_flight(flight)
    names = list(flight.tables) if tables is None else tables
    missing = [n for n in names if n not in flight.tables]
    if missing:
        raise HeliidError(f"no table(s) {missing} in this flight")
    known = channels()
    buf = io.BytesIO()
    w = Writer(buf, compression=CompressionType.ZSTD)
    w.start(profile="", library=f"heliid {__version__}")
    for name in names:
        df = flight.tables[name]
        for c in df.columns:
            if df[c].dtype.kind not in "biuf":
                raise HeliidError(f"table {name!r} column {c!r}: dtype {df[c].dtype} cannot be exported")
        schema_id = w.register_schema(
            name=f"heliid.{name}", encoding=SchemaEncoding.JSONSchema, data=json.dumps(_schema_for(df)).encode()
        )
        meta = {
            "heliid.dtypes": json.dumps({str(c): str(df[c].dtype) for c in df.columns}),
            "units": json.dumps({str(c): known[c].unit for c in df.columns if c in known}),
        }
        channel_id = w.register_channel(
            topic=f"/{name}", message_encoding=MessageEncoding.JSON, schema_id=schema_id, metadata=meta
        )
        cols = [str(c) for c in df.columns]
        keys = [json.dumps(c) for c in cols]
        text_cols = [_json_values(df[c].to_numpy()) for c in df.columns]
        t = df["time"].to_numpy(dtype=np.float64) if "time" in df.columns else np.zeros(len(df))
        ns = np.where(np.isfinite(t), np.clip(np.round(t * 1e9), 0, 2**63 - 1), 0).astype(np.uint64)
        for i, row in enumerate(zip(*text_cols)):
            data = "{" + ",".join(f"{k}:{v}" for k, v in zip(keys, row)) + "}"
            log_time = int(ns[i])
            w.add_message(channel_id, log_time=log_time, publish_time=log_time, sequence=i, data=data.encode())
    w.add_metadata(
        "heliid.flight",
        {
            "meta": to_json_text(flight.meta, indent=None),
            "segments": to_json_text(flight.segments, indent=None),
            "quality": to_json_text(flight.quality, indent=None),
            "tables": json.dumps(names),
        },
    )
    w.finish()
    return atomic_write_bytes(path, buf.getvalue())
