"""The DataFlash reader's per-definition format cache and string decoding: no state leaks between logs."""

from __future__ import annotations

import struct

import numpy as np
import pandas as pd

from tests.logs.test_dataflash import _fmt, _read, make_dataflash


def _att_log(fmt: str, values: tuple) -> bytes:
    out = bytearray(_fmt(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns"))
    out += _fmt(17, "ATT", fmt, "TimeUS,Roll,Pitch,Yaw")
    for i in range(5):
        out += b"\xa3\x95\x11" + struct.pack("<Q" + fmt[1:].replace("c", "h"), 1000 * (i + 1), *values)
    return bytes(out)


def test_same_type_different_layouts_in_sequence(tmp_path):
    a, b = tmp_path / "a.bin", tmp_path / "b.bin"
    a.write_bytes(_att_log("Qccc", (100, -200, 300)))  # centi-degrees, scaled by 0.01
    b.write_bytes(_att_log("Qfff", (1.5, -2.5, 3.5)))
    first = _read(a).streams["ATT"]
    got_b = _read(b).streams["ATT"]
    again = _read(a).streams["ATT"]
    np.testing.assert_array_equal(first["Roll"].to_numpy(), np.full(5, 100 / 100.0))
    np.testing.assert_array_equal(got_b["Roll"].to_numpy(), np.full(5, 1.5, np.float32))
    assert got_b["Roll"].dtype == np.float32
    pd.testing.assert_frame_equal(first, again, check_exact=True)


def test_string_columns_utf8_latin1_and_embedded_nul(tmp_path):
    base = make_dataflash(n=8, sweep=False)
    extra = b""
    for text in (b"caf\xc3\xa9 ok", b"bad \xe9 latin", b"cut\x00after", b"plain"):
        extra += b"\xa3\x95\x0e" + struct.pack("<Q64s", 5000, text)  # MSG (type 14)
    p = tmp_path / "s.bin"
    p.write_bytes(base + extra)
    msgs = list(_read(p).streams["MSG"]["Message"])
    assert msgs[-4:] == ["café ok", "bad é latin", "cut", "plain"]
