"""Property-based damage tests for the DataFlash reader: flipped, cut and spliced bytes.

Whatever the bytes, read_dataflash returns data (with warnings) or raises a HeliidError; it never crashes or
hangs. Examples are small: a synthetic heli log and 48 KiB prefixes of the real logs.
"""

from __future__ import annotations

import os
import tempfile
import warnings

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_dataflash import REAL_FILES, make_dataflash

from heliid.errors import HeliidError
from heliid.logs.readers.dataflash import read_dataflash

BASES = [make_dataflash(n=80)] + [p.read_bytes()[: 48 * 1024] for p in REAL_FILES]


@st.composite
def damaged(draw):
    data = bytearray(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "cut", "splice", "insert", "zero", "fake_header"]))
        n = len(data)
        if n == 0:
            break
        at = draw(st.integers(0, n - 1))
        if kind == "flip":
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == "cut":
            del data[at:]
        elif kind == "splice":
            src = draw(st.integers(0, n - 1))
            data[at:at] = data[src:src + draw(st.integers(1, 200))]
        elif kind == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=64))
        elif kind == "fake_header":  # a record header of a random type, possibly a FMT with a bad layout
            data[at:at] = bytes([0xA3, 0x95, draw(st.integers(0, 255))]) + draw(st.binary(max_size=90))
        else:
            data[at:at + draw(st.integers(1, 512))] = bytes(min(512, n - at))
    return bytes(data)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(damaged())
def test_damaged_dataflash_gives_data_or_clean_error(data):
    fd, name = tempfile.mkstemp(suffix=".bin")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                raw = read_dataflash(name)
                frames = dict(raw.streams)
            except HeliidError as exc:
                assert "\n" not in str(exc)
                return
    finally:
        os.unlink(name)
    assert 0 <= raw.bytes_read <= len(data)
    for sname, df in frames.items():
        assert "time" in df.columns, sname
