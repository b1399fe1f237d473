"""The onboard SD-card format: bit-exact round trip, conformance to the written spec, damage handling."""

from __future__ import annotations

import hashlib
import json
import os
import struct
import warnings
import zlib

import numpy as np
import pandas as pd
import pytest
from logs_synth import make_tables

from heliid.errors import DataLossWarning, HeliidError, LogFormatError
from heliid.logs import Flight, read_onboard, write_onboard
from heliid.logs.readers import detect_format, read_log

DTYPE_CODES = {
    1: "<f8",
    2: "<f4",
    3: "<i8",
    4: "<i4",
    5: "<i2",
    6: "i1",
    7: "<u8",
    8: "<u4",
    9: "<u2",
    10: "u1",
    11: "?",
}


def spec_decode(data: bytes):
    """An independent, per-sample decoder written from logs_schema/onboard-format.md (the test oracle)."""
    assert data[:12] == b"\x89HELILOG\r\n\x1a\n"
    version, flags, block_size, header_size, header_used, ng, nc, vlen, plen = struct.unpack_from(
        "<HHIIIHHII", data, 12
    )
    assert version == 1 and header_size % 512 == 0 and block_size % 512 == 0
    assert struct.unpack_from("<I", data, header_used - 4)[0] == zlib.crc32(data[: header_used - 4])
    pos, groups = 64, []
    for _ in range(ng):
        name, rate, gid, nch, rsize = struct.unpack_from("<32sdHHI", data, pos)
        groups.append({"name": name.rstrip(b"\0").decode(), "rsize": rsize, "cols": [("time", "<f8")]})
        pos += 48
    for _ in range(nc):
        name, unit, code, gid = struct.unpack_from("<32s16sBB", data, pos)
        groups[gid]["cols"].append((name.rstrip(b"\0").decode(), DTYPE_CODES[code]))
        pos += 64
    vehicle = data[pos : pos + vlen].decode()
    params = json.loads(data[pos + vlen : pos + vlen + plen])
    rows = {g["name"]: [] for g in groups}
    events = []
    off = header_size
    while off + block_size <= len(data):
        magic, crc, seq, btype, gid, count, plen_b = struct.unpack_from("<4sIIHHII", data, off)
        assert magic == b"HBLK" and crc == zlib.crc32(data[off + 8 : off + block_size])
        p = off + 24
        if btype == 1:
            g = groups[gid]
            fmt = "<" + "".join(
                {
                    "<f8": "d",
                    "<f4": "f",
                    "<i8": "q",
                    "<i4": "i",
                    "<i2": "h",
                    "i1": "b",
                    "<u8": "Q",
                    "<u4": "I",
                    "<u2": "H",
                    "u1": "B",
                    "?": "?",
                }[d]
                for _, d in g["cols"]
            )
            assert struct.calcsize(fmt) == g["rsize"] and plen_b == count * g["rsize"]
            for k in range(count):
                rows[g["name"]].append(struct.unpack_from(fmt, data, p + k * g["rsize"]))
        elif btype == 2:
            events += [json.loads(line) for line in data[p : p + plen_b].decode().splitlines() if line]
        off += block_size
    frames = {
        g["name"]: pd.DataFrame.from_records(rows[g["name"]], columns=[c for c, _ in g["cols"]]).astype(dict(g["cols"]))
        for g in groups
    }
    return frames, vehicle, params, events


def assert_bit_exact(a: pd.DataFrame, b: pd.DataFrame) -> None:
    assert list(a.columns) == list(b.columns)
    for c in a.columns:
        x, y = a[c].to_numpy(), b[c].to_numpy()
        assert x.dtype == y.dtype, c
        assert x.tobytes() == y.tobytes(), c


def test_round_trip_bit_exact_and_matches_spec(tmp_path, tables):
    tables["imu"].loc[3, "p"] = np.nan
    tables["imu"].loc[4, "q"] = np.inf
    tables["imu"].loc[5, "r"] = -0.0
    segs = [{"kind": "sweep", "t_start": 0.5, "t_end": 3.0, "axis": "delta_lat", "f_min_hz": 0.3, "f_max_hz": 12.0}]
    path = write_onboard(
        Flight(tables, {"vehicle": "trex-700", "params": {"mass": 8.2, "name": "x"}}, segs), tmp_path / "f.hlog"
    )
    log = read_onboard(path)
    assert log.vehicle == "trex-700" and log.params == {"mass": 8.2, "name": "x"} and log.segments == segs
    assert not log.warnings
    for name, df in tables.items():
        assert_bit_exact(df, log.tables[name])
    frames, vehicle, params, events = spec_decode(path.read_bytes())
    assert vehicle == "trex-700" and params["parameters"]["mass"] == 8.2 and events == segs
    for name, df in tables.items():
        assert_bit_exact(df, frames[name])
    assert os.path.getsize(path) % 512 == 0
    assert detect_format(path) == "onboard"
    raw = read_log(path)
    assert raw.format == "onboard" and set(raw.streams) == set(tables)


@pytest.mark.parametrize("block_size", [512, 1024, 16384])
def test_block_sizes_and_empty_table(tmp_path, tables, block_size):
    tables["empty"] = pd.DataFrame({"time": np.empty(0), "x": np.empty(0, dtype=np.int32)})
    log = read_onboard(write_onboard(tables, tmp_path / "f.hlog", block_size=block_size))
    assert log.block_size == block_size
    for name, df in tables.items():
        assert_bit_exact(df, log.tables[name])


def _blocks(path):
    data = path.read_bytes()
    header_size, block_size = struct.unpack_from("<I", data, 20)[0], struct.unpack_from("<I", data, 16)[0]
    return data, header_size, block_size


def test_damaged_block_costs_only_that_block(tmp_path, tables):
    path = write_onboard(tables, tmp_path / "f.hlog")
    data, hs, bs = _blocks(path)
    k = 7
    off = hs + k * bs
    _, _, seq, btype, gid, count, _ = struct.unpack_from("<4sIIHHII", data, off)
    bad = bytearray(data)
    bad[off + 100] ^= 0x55
    (tmp_path / "bad.hlog").write_bytes(bytes(bad))
    with pytest.warns(
        DataLossWarning, match=rf"bytes {off}-{off + bs}: 1 damaged block.*CRC mismatch.*{count} samples"
    ):
        log = read_onboard(tmp_path / "bad.hlog")
    frames, *_ = spec_decode(data)
    lost_name = list(tables)[gid]
    for name, df in tables.items():
        got = log.tables[name]
        if name != lost_name:
            assert_bit_exact(df, got)
        else:  # exactly the damaged block's samples are missing, the rest is intact
            assert len(got) == len(df) - count
            kept = df[~df["time"].isin(set(df["time"]) - set(got["time"]))].reset_index(drop=True)
            assert_bit_exact(kept, got)


def test_truncated_file_yields_everything_before_the_cut(tmp_path, tables):
    path = write_onboard(tables, tmp_path / "f.hlog")
    data, hs, bs = _blocks(path)
    cut = hs + 10 * bs + 1000
    (tmp_path / "cut.hlog").write_bytes(data[:cut])
    with pytest.warns(DataLossWarning, match=rf"byte {hs + 10 * bs}: file ends 1000 bytes into"):
        log = read_onboard(tmp_path / "cut.hlog")
    whole = read_onboard(path)
    oracle, *_ = spec_decode(data[: hs + 10 * bs])
    for name in tables:
        assert_bit_exact(oracle[name], log.tables[name])
        assert_bit_exact(whole.tables[name].iloc[: len(log.tables[name])].reset_index(drop=True), log.tables[name])
    assert log.bytes_read == hs + 10 * bs


def test_preallocated_zero_tail_is_not_data_loss(tmp_path, tables):
    path = write_onboard(tables, tmp_path / "f.hlog")
    data, hs, bs = _blocks(path)
    (tmp_path / "z.hlog").write_bytes(data + bytes(5 * bs))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        log = read_onboard(tmp_path / "z.hlog")
    for name, df in tables.items():
        assert_bit_exact(df, log.tables[name])


def test_missing_blocks_in_sequence_are_reported(tmp_path, tables):
    path = write_onboard(tables, tmp_path / "f.hlog")
    data, hs, bs = _blocks(path)
    dropped = data[: hs + 3 * bs] + data[hs + 5 * bs :]
    (tmp_path / "d.hlog").write_bytes(dropped)
    with pytest.warns(DataLossWarning, match="sequence jumps from 2 to 5: 2 block"):
        read_onboard(tmp_path / "d.hlog")


def test_damaged_header_and_wrong_kind_are_clean_errors(tmp_path, tables):
    path = write_onboard(tables, tmp_path / "f.hlog")
    data = bytearray(path.read_bytes())
    data[70] ^= 1
    (tmp_path / "h.hlog").write_bytes(bytes(data))
    with pytest.raises(LogFormatError, match="header CRC mismatch"):
        read_onboard(tmp_path / "h.hlog")
    (tmp_path / "e.hlog").write_bytes(b"")
    with pytest.raises(LogFormatError, match="empty file"):
        read_onboard(tmp_path / "e.hlog")
    (tmp_path / "t.hlog").write_bytes(bytes(path.read_bytes()[:40]))
    with pytest.raises(LogFormatError, match="too short"):
        read_onboard(tmp_path / "t.hlog")
    (tmp_path / "o.hlog").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(600))
    with pytest.raises(LogFormatError, match="bad magic"):
        read_onboard(tmp_path / "o.hlog")


def test_malicious_header_lengths_do_not_allocate(tmp_path, tables):
    """Absurd counts with a valid CRC: rejected by the length checks against the file size."""
    path = write_onboard(tables, tmp_path / "f.hlog")
    data = bytearray(path.read_bytes())
    header_used = struct.unpack_from("<I", data, 24)[0]
    for fields in ({"n_channels": 65535}, {"params_len": 0xFFFFFFF0}, {"header_used": 0xFFFFFFF0}):
        bad = bytearray(data)
        if "n_channels" in fields:
            struct.pack_into("<H", bad, 30, fields["n_channels"])
        if "params_len" in fields:
            struct.pack_into("<I", bad, 36, fields["params_len"])
        if "header_used" in fields:
            struct.pack_into("<I", bad, 24, fields["header_used"])
        struct.pack_into("<I", bad, header_used - 4, zlib.crc32(bytes(bad[: header_used - 4])))
        (tmp_path / "m.hlog").write_bytes(bytes(bad))
        with pytest.raises(LogFormatError, match="inconsistent"):
            read_onboard(tmp_path / "m.hlog")


def test_block_header_lies_are_skipped(tmp_path, tables):
    """A block whose count exceeds its capacity (CRC recomputed, so only the layout check can catch it)."""
    path = write_onboard(tables, tmp_path / "f.hlog")
    data, hs, bs = _blocks(path)
    bad = bytearray(data)
    off = hs + 2 * bs
    struct.pack_into("<I", bad, off + 16, 10**9)
    struct.pack_into("<I", bad, off + 4, zlib.crc32(bytes(bad[off + 8 : off + bs])))
    (tmp_path / "l.hlog").write_bytes(bytes(bad))
    with pytest.warns(DataLossWarning, match="impossible block header"):
        log = read_onboard(tmp_path / "l.hlog")
    assert sum(len(df) for df in log.tables.values()) < sum(len(df) for df in tables.values())


def test_input_read_only_and_unchanged(tmp_path, tables):
    path = write_onboard(tables, tmp_path / "f.hlog")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    os.chmod(path, 0o444)
    read_onboard(path)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == digest


def test_write_is_atomic_on_interrupt(tmp_path, tables, monkeypatch):
    import heliid.logs.onboard as onboard

    calls = {"n": 0}
    real = onboard.zlib.crc32

    def crc_then_interrupt(*a):
        calls["n"] += 1
        if calls["n"] > 3:
            raise KeyboardInterrupt
        return real(*a)

    monkeypatch.setattr(onboard.zlib, "crc32", crc_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        write_onboard(tables, tmp_path / "f.hlog")
    assert list(tmp_path.iterdir()) == []


def test_unsupported_column_is_a_user_error(tmp_path):
    df = pd.DataFrame({"time": [0.0, 1.0], "name": ["a", "b"]})
    with pytest.raises(HeliidError, match="column 'name'"):
        write_onboard({"t": df}, tmp_path / "f.hlog")


def test_many_tables_interleave_in_time_order(tmp_path):
    tabs = make_tables(seed=3, duration_s=20.0)
    path = write_onboard(tabs, tmp_path / "f.hlog", block_size=512)
    data, hs, bs = _blocks(path)
    last_t = []
    for off in range(hs, len(data), bs):
        _, _, seq, btype, gid, count, _ = struct.unpack_from("<4sIIHHII", data, off)
        if btype == 1 and count:
            rsize = struct.unpack_from("<I", data, 64 + 48 * gid + 44)[0]
            last_t.append(struct.unpack_from("<d", data, off + 24 + (count - 1) * rsize)[0])
    assert np.all(np.diff(last_t) >= 0)  # a logger flushes each buffer when full: blocks in time order


def test_blocks_out_of_order_are_put_back_by_sequence(tmp_path, tables):
    path = write_onboard(tables, tmp_path / "f.hlog")
    data, hs, bs = _blocks(path)
    blocks = [data[hs + i * bs : hs + (i + 1) * bs] for i in range((len(data) - hs) // bs)]
    blocks[2], blocks[5] = blocks[5], blocks[2]  # a logger (or a copy tool) wrote two blocks out of order
    (tmp_path / "o.hlog").write_bytes(data[:hs] + b"".join(blocks))
    with pytest.warns(DataLossWarning, match="re-ordered by sequence"):
        log = read_onboard(tmp_path / "o.hlog")
    for name, df in tables.items():
        assert_bit_exact(df, log.tables[name])
