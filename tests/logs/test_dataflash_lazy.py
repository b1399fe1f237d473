"""DataFlash reader: columns made on first use (strided views of the packed records, no record dtype) against
an eager decode through a full numpy record dtype built here, per format character and on the real logs; reads
with the layout cache emptied and warm give the same warnings and values on damaged files."""

from __future__ import annotations

import os
import struct
import tempfile
import warnings

import numpy as np
import pandas as pd
import pytest
from damage import damaged_bytes
from hypothesis import HealthCheck, given, settings
from test_dataflash import REAL_FILES, _fmt, _read, make_dataflash, needs_real
from test_dataflash_fuzz import BASES, _fake_header

from heliid.errors import HeliidError
from heliid.logs.readers import dataflash as D

# format character -> (numpy field dtype, divisor applied on decode or None, string?)  (LOG-FORMATS.md)
EAGER = {"b": ("<i1", None), "B": ("<u1", None), "h": ("<i2", None), "H": ("<u2", None), "i": ("<i4", None),
         "I": ("<u4", None), "q": ("<i8", None), "Q": ("<u8", None), "f": ("<f4", None), "d": ("<f8", None),
         "g": ("<f2", None), "n": ("S4", None), "N": ("S16", None), "Z": ("S64", None), "a": (("<i2", (32,)), None),
         "c": ("<i2", 100.0), "C": ("<u2", 100.0), "e": ("<i4", 100.0), "E": ("<u4", 100.0), "L": ("<i4", 1e7),
         "M": ("<i1", None)}


def _text(b: bytes) -> str:
    b = b.split(b"\0", 1)[0]
    try:
        return b.decode("utf-8")
    except UnicodeDecodeError:
        return b.decode("latin-1")


def eager_columns(fmt: str, cols: list[str], records: bytes) -> dict[str, np.ndarray]:
    """Every column of ``records`` (whole records, header included) through one structured dtype (the reader's
    former eager path), decoded by the documented rules."""
    dt = np.dtype({"names": ["_hdr", *cols], "formats": ["V3", *(EAGER[c][0] for c in fmt)]})
    rec = np.frombuffer(records, dt)
    out = {}
    for col, ch in zip(cols, fmt):
        v, div = rec[col], EAGER[ch][1]
        if ch in "nNZ":
            out[col] = np.array([_text(x) for x in v.tolist()], dtype=object)
        elif ch == "a":
            out.update((f"{col}[{j}]", v[:, j]) for j in range(32))
        else:
            out[col] = v if div is None else v.astype(np.float64) / div
    return out


def assert_columns_equal(lazy, eager, where):
    for col, want in eager.items():
        got = lazy[col]
        assert got.dtype == want.dtype, (where, col, got.dtype, want.dtype)
        if want.dtype.kind == "O":
            assert list(got) == list(want), (where, col)
        else:
            np.testing.assert_array_equal(got, want, err_msg=f"{where}.{col}")


@pytest.mark.parametrize("fmt", ["QbBhHiIqfdgnNZ", "QacCeELMN"])  # every character (16 at most a FMT)
def test_every_format_character_first_use_equals_eager_dtype(tmp_path, fmt):
    cols = ["TimeUS", *"ABCDEFGHIJKLMNO"[:len(fmt) - 1]]
    payload = np.dtype({"names": cols, "formats": [EAGER[c][0] for c in fmt]})
    n_off = payload.fields[cols[fmt.index("N")]][1]
    rng = np.random.default_rng(11)
    recs = bytearray()
    for i in range(37):
        body = bytearray(rng.integers(0, 256, payload.itemsize, dtype=np.uint8).tobytes())
        body[:8] = struct.pack("<Q", 1000 * (i + 1))
        if i % 5 == 0:
            body[n_off:n_off + 4] = b"ok\0x"  # a NUL inside a string field: cut there
        recs += b"\xa3\x95\x40" + bytes(body)
    log = _fmt(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")
    log += b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", 0x40, 3 + payload.itemsize, b"ALLC", fmt.encode(),
                                        ",".join(cols).encode())
    p = tmp_path / "all.bin"
    p.write_bytes(log + bytes(recs))
    D._RAW_FORMAT_CACHE.clear()
    raw = _read(p)
    assert raw.warnings == []
    lazy = raw.streams.columns("ALLC")
    eager = eager_columns(fmt, cols, bytes(recs))
    assert list(lazy) == ["time", *eager]
    assert_columns_equal(lazy, eager, "ALLC")
    np.testing.assert_array_equal(lazy["time"], eager["TimeUS"].astype(np.float64) * 1e-6)
    assert sum(s.startswith("ok") for s in lazy[cols[fmt.index("N")]]) >= 8
    df = raw.streams["ALLC"]  # the DataFrame holds the same values
    for col, want in eager.items():
        assert_columns_equal({col: df[col].to_numpy()}, {col: want}, "frame")


def _plain_walk(data: bytes):
    """Independent framing of a clean log: type -> (Name, Format, Columns, its records' bytes)."""
    lengths, defs, recs, pos = {0x80: 89}, {}, {}, 0
    while pos + 3 <= len(data):
        assert data[pos:pos + 2] == b"\xa3\x95"
        t = data[pos + 2]
        ln = lengths[t]
        if pos + ln > len(data):
            break
        if t == 0x80:
            ft, flen = data[pos + 3], data[pos + 4]
            lengths[ft] = flen
            name, fmt, cols = (_text(data[pos + a:pos + b]) for a, b in ((5, 9), (9, 25), (25, 89)))
            defs[ft] = (name, fmt, cols.split(","))
        recs.setdefault(t, bytearray()).extend(data[pos:pos + ln])
        pos += ln
    return {t: (*defs[t], bytes(b)) for t, b in recs.items() if t != 0x80}


@needs_real
@pytest.mark.parametrize("path", REAL_FILES, ids=[p.name for p in REAL_FILES])
def test_real_logs_first_use_columns_equal_eager_dtype(path):
    D._RAW_FORMAT_CACHE.clear()
    raw = _read(path)
    inst = raw.meta["instance_fields"]
    checked = 0
    for name, fmt, cols, records in _plain_walk(path.read_bytes()).values():
        if name in ("FMTU", "UNIT", "MULT", *raw.meta["untimed_types"]) or len(set(cols)) != len(cols):
            continue
        eager = eager_columns(fmt, cols, records)
        if name in inst:
            iv = eager[inst[name]]
            for u in pd.unique(iv):
                key = f"{name}[{u}]"
                assert_columns_equal(raw.streams.columns(key), {k: v[iv == u] for k, v in eager.items()}, key)
                checked += 1
        else:
            assert_columns_equal(raw.streams.columns(name), eager, name)
            checked += 1
    assert checked == len(raw.streams)


@needs_real
def test_a_read_makes_only_the_column_layouts_it_uses():
    path = max(REAL_FILES, key=lambda p: p.stat().st_size)
    D._RAW_FORMAT_CACHE.clear()
    raw = _read(path)
    fmts = {f.name: f for f in D._RAW_FORMAT_CACHE.values()}
    assert "offsets" in vars(fmts["PARM"])  # params are decoded by the read
    assert "offsets" not in vars(fmts["ATT"])  # nothing of ATT's columns but its time, from time_spec
    cols = raw.streams.columns("ATT")
    assert "offsets" in vars(fmts["ATT"])
    pd.testing.assert_frame_equal(raw.streams["ATT"], pd.DataFrame(dict(cols)), check_exact=True)


def _read_all(name: str, cold: bool):
    if cold:
        D._RAW_FORMAT_CACHE.clear()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            raw = D.read_dataflash(name)
        except HeliidError as exc:
            return str(exc), None
    return raw, dict(raw.streams)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(damaged_bytes(BASES, {"fake_header": _fake_header}))
def test_damaged_logs_same_warnings_and_values_cold_and_warm(data):
    fd, name = tempfile.mkstemp(suffix=".bin")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        cold, cold_frames = _read_all(name, cold=True)
        _read_all(name, cold=False)  # columns made once more from the cached layouts
        warm, warm_frames = _read_all(name, cold=False)
    finally:
        os.unlink(name)
    if cold_frames is None:
        assert warm_frames is None and warm == cold
        return
    assert warm.warnings == cold.warnings
    assert list(warm_frames) == list(cold_frames)
    for k, df in cold_frames.items():
        pd.testing.assert_frame_equal(warm_frames[k], df, check_exact=True)
    assert repr(warm.params) == repr(cold.params) and warm.messages == cold.messages
    # repr, not ==: a segment field may be NaN (e.g. SIDS with a damaged TR-TFout), and NaN != NaN
    assert repr(warm.segments) == repr(cold.segments) and repr(warm.meta) == repr(cold.meta)


def test_synthetic_heli_log_cold_equals_warm(tmp_path):
    p = tmp_path / "heli.bin"
    p.write_bytes(make_dataflash())
    a, fa = _read_all(str(p), cold=True)
    b, fb = _read_all(str(p), cold=False)
    assert a.warnings == b.warnings == []
    for k in fa:
        pd.testing.assert_frame_equal(fa[k], fb[k], check_exact=True)


@pytest.mark.parametrize("n", [1, 2, 3, 10, 11, 1731])
def test_median_equals_numpy(n):
    rng = np.random.default_rng(n)
    for scale in (1e-6, 1.0, 1e9):
        x = rng.normal(size=n) * scale
        x[: n // 3] = x[0]  # ties
        assert D._median(x) == np.median(x)
