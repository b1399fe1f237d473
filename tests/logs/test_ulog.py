"""ULog reader: values against pyulog's own parse of the real logs, truncation, damage, bad headers.

Real logs are read from ../shared/data/real-logs/ulog (never copied into the repository); those tests skip
with the reason when the folder is absent. ``make_ulog`` writes small synthetic ULogs with known content.
"""

from __future__ import annotations

import contextlib
import io
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest

from heliid.errors import DataLossWarning, DataQualityWarning, LogFormatError
from heliid.logs.readers.ulog import NAV_STATE_NAMES, read_ulog

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real-logs" / "ulog"
REAL_FILES = sorted(REAL.glob("*.ulg")) if REAL.is_dir() else []
needs_real = pytest.mark.skipif(not REAL_FILES, reason=f"real ULog files not found in {REAL}")

MAGIC = b"ULog\x01\x12\x35"


# ---------------------------------------------------------------- a small ULog writer (test data with known truth)
def _msg(typ: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(typ)) + payload


def make_ulog(n: int = 200, start_us: int = 1_000_000, incompat0: int = 0, formats: list[str] | None = None,
              extra_subs: list[tuple[int, int, str]] = (), times: np.ndarray | None = None,
              dropout_after: int | None = None) -> bytes:
    """A ULog with vehicle_attitude.0 (q), sensor_gyro.0/.1 (multi-instance), a param, a message, a mode change."""
    out = bytearray(MAGIC + b"\x01" + struct.pack("<Q", start_us))
    out += _msg("B", bytes(8) + bytes([incompat0]) + bytes(7) + bytes(24))
    fmts = formats or []
    fmts = ["vehicle_attitude:uint64_t timestamp;float[4] q;",
            "sensor_gyro:uint64_t timestamp;uint64_t timestamp_sample;float x;float y;float z;uint8_t[3] _padding0;",
            "vehicle_status:uint64_t timestamp;uint8_t nav_state;"] + fmts
    info_key = b"char[3] sys_name"
    out += _msg("I", bytes([len(info_key)]) + info_key + b"PX4")
    for f in fmts:
        out += _msg("F", f.encode())
    key = b"float MC_ROLL_P"
    out += _msg("P", bytes([len(key)]) + key + struct.pack("<f", 6.5))
    out += _msg("A", struct.pack("<BH", 0, 1) + b"vehicle_attitude")
    out += _msg("A", struct.pack("<BH", 0, 2) + b"sensor_gyro")
    out += _msg("A", struct.pack("<BH", 1, 3) + b"sensor_gyro")
    out += _msg("A", struct.pack("<BH", 0, 4) + b"vehicle_status")
    for multi, mid, name in extra_subs:
        out += _msg("A", struct.pack("<BH", multi, mid) + name.encode())
    out += _msg("L", b"6" + struct.pack("<Q", start_us + 5) + b"hello heli")
    t = start_us + 4000 * np.arange(n, dtype=np.int64) if times is None else times
    for i in range(n):
        ang = 0.01 * i
        q = (np.cos(ang / 2), 0.0, 0.0, np.sin(ang / 2))
        out += _msg("D", struct.pack("<HQ4f", 1, int(t[i]), *q))
        # trailing padding is not written (the PX4 logger omits it; pyulog drops it from the format)
        out += _msg("D", struct.pack("<HQQ3f", 2, int(t[i]) + 10, int(t[i]), i, -i, 0.5 * i))
        out += _msg("D", struct.pack("<HQQ3f", 3, int(t[i]) + 20, int(t[i]) + 1, 2 * i, 0.0, 1.0))
        if i in (0, n // 2):
            out += _msg("D", struct.pack("<HQB", 4, int(t[i]), 2 if i == 0 else 15))
        if dropout_after is not None and i == dropout_after:
            out += _msg("O", struct.pack("<H", 25))
    return bytes(out)


def _read(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_ulog(path)


def _pyulog(path):
    from pyulog import ULog

    with contextlib.redirect_stdout(io.StringIO()):
        return ULog(str(path))


def message_boundaries(data: bytes, start: int = 16) -> list[int]:
    """Independent, plain-Python framing: offsets where messages start (clean files, no appended data)."""
    out, pos = [], start
    while pos + 3 <= len(data):
        size = data[pos] | (data[pos + 1] << 8)
        if pos + 3 + size > len(data):
            break
        out.append(pos)
        pos += 3 + size
    out.append(pos)
    return out


# ---------------------------------------------------------------- real files against pyulog
@pytest.fixture(scope="module", params=REAL_FILES, ids=[p.name for p in REAL_FILES])
def real(request):
    return request.param, _read(request.param), _pyulog(request.param)


@needs_real
def test_every_topic_and_field_equals_pyulog(real):
    path, raw, ref = real
    assert len(raw.streams) == len({(d.name, d.multi_id) for d in ref.data_list}) - sum(
        1 for d in ref.data_list if not np.any(d.data["timestamp"] != 0))
    for d in ref.data_list:
        name = f"{d.name}.{d.multi_id}"
        ts = d.data["timestamp"].astype(np.int64)
        t_us = ts
        if "timestamp_sample" in d.data:
            tss = d.data["timestamp_sample"].astype(np.int64)
            t_us = np.where(tss > 0, tss, ts)
        keep = t_us != 0
        if not keep.any():
            assert name not in raw.streams
            continue
        df = raw.streams[name]
        np.testing.assert_array_equal(df["time"].to_numpy(), t_us[keep] * 1e-6, err_msg=name)
        for field, values in d.data.items():
            np.testing.assert_array_equal(df[field].to_numpy(), values[keep], err_msg=f"{name}.{field}")


@needs_real
def test_params_messages_info_and_modes_equal_pyulog(real):
    path, raw, ref = real
    assert raw.params == {k: (v.item() if hasattr(v, "item") else v) for k, v in ref.initial_parameters.items()}
    assert [m["text"] for m in raw.messages if "tag" not in m] == [m.message for m in ref.logged_messages]
    assert raw.meta["sys_name"] == ref.msg_info_dict.get("sys_name")
    changes = ref.get_dataset("vehicle_status").list_value_changes("nav_state")
    assert [s["t_start"] for s in raw.segments] == [t * 1e-6 for t, _ in changes]
    assert [s["mode"] for s in raw.segments] == [NAV_STATE_NAMES[int(v)] for _, v in changes]
    assert raw.bytes_read == path.stat().st_size
    assert not any("truncated" in w for w in raw.warnings)


@needs_real
def test_multi_instance_topics_stay_apart():
    raw = _read(REAL / "px4_vtol_small.ulg")
    ref = _pyulog(REAL / "px4_vtol_small.ulg")
    for k in range(3):
        df = raw.streams[f"sensor_accel.{k}"]
        np.testing.assert_array_equal(df["x"].to_numpy(), ref.get_dataset("sensor_accel", k).data["x"])
    assert not np.array_equal(raw.streams["sensor_accel.0"]["x"], raw.streams["sensor_accel.1"]["x"])


@needs_real
def test_dropout_reported():
    with pytest.warns(DataQualityWarning, match="dropout"):
        raw = read_ulog(REAL / "px4_vtol_small.ulg")
    assert raw.meta["dropouts"] and raw.meta["dropouts"][0]["duration_s"] == pytest.approx(0.030)


@needs_real
@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9, 0.999])
def test_real_file_cut_mid_message_warns_with_offset_and_keeps_prefix(tmp_path, fraction):
    for path in REAL_FILES:
        data = path.read_bytes()
        full = _read(path)
        bounds = message_boundaries(data)
        end = len(data)
        if "appended" in path.name:
            end = 434_000  # stay in the first data segment (appended offsets start at 434369)
            bounds = [b for b in bounds if b < end]
        cut_msg = next(b for b in bounds if b >= int(end * fraction))
        nxt = bounds[bounds.index(cut_msg) + 1]
        cut = cut_msg + max(1, (nxt - cut_msg) // 2)  # mid-message (header or payload)
        out = tmp_path / f"cut_{fraction}_{path.name}"
        out.write_bytes(data[:cut])
        with pytest.warns(DataLossWarning, match=rf"byte {cut_msg}: file (truncated|ends inside)"):
            raw = read_ulog(out)
        assert raw.bytes_read == cut_msg
        ref = _pyulog(out)
        for name, df in raw.streams.items():
            whole = full.streams[name]
            n = len(df)
            assert n <= len(whole)
            np.testing.assert_array_equal(df["time"].to_numpy(), whole["time"].to_numpy()[:n], err_msg=name)
        assert sum(len(df) for df in raw.streams.values()) <= sum(len(d.data["timestamp"]) for d in ref.data_list)


@needs_real
def test_real_file_cut_at_a_message_boundary_has_no_truncation_warning(tmp_path):
    path = REAL / "px4_fixedwing_short.ulg"
    data = path.read_bytes()
    b = message_boundaries(data)[len(message_boundaries(data)) // 2]
    out = tmp_path / "clean_cut.ulg"
    out.write_bytes(data[:b])
    raw = _read(out)
    assert raw.bytes_read == b and not any("truncated" in w for w in raw.warnings)


# ---------------------------------------------------------------- synthetic files with known truth
def test_synthetic_values_multi_instance_params_messages(tmp_path):
    p = tmp_path / "s.ulg"
    p.write_bytes(make_ulog(n=100))
    raw = _read(p)
    assert set(raw.streams) == {"vehicle_attitude.0", "sensor_gyro.0", "sensor_gyro.1", "vehicle_status.0"}
    g0, g1 = raw.streams["sensor_gyro.0"], raw.streams["sensor_gyro.1"]
    np.testing.assert_array_equal(g0["x"], np.arange(100, dtype=np.float32))
    np.testing.assert_array_equal(g1["x"], 2 * np.arange(100, dtype=np.float32))
    # time from timestamp_sample (1 µs after the attitude's timestamp for instance 1), both raw columns kept
    np.testing.assert_array_equal(g1["time"], (1_000_001 + 4000 * np.arange(100)) * 1e-6)
    assert {"timestamp", "timestamp_sample"} <= set(g1.columns)
    assert raw.params == {"MC_ROLL_P": pytest.approx(6.5)}
    assert raw.messages == [{"time": pytest.approx(1.000005), "level": "INFO", "text": "hello heli"}]
    assert [s["mode"] for s in raw.segments] == ["POSCTL", "STAB"]
    assert raw.segments[0]["t_end"] == raw.segments[1]["t_start"]
    assert raw.meta["sys_name"] == "PX4"


def test_backwards_and_impossible_timestamps(tmp_path):
    t = 1_000_000 + 4000 * np.arange(50, dtype=np.int64)
    t[10] = t[8]  # goes backwards at 10
    t[20] = 1 << 62  # impossible
    p = tmp_path / "t.ulg"
    p.write_bytes(make_ulog(n=50, times=t))
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        raw = read_ulog(p)
    cats = {(w.category, str(w.message).split(": ", 2)[-1][:20]) for w in rec}
    assert any(c is DataQualityWarning for c, _ in cats)
    assert any("time goes backwards" in w for w in raw.warnings)
    assert any("impossible timestamps dropped" in w for w in raw.warnings)
    assert len(raw.streams["vehicle_attitude.0"]) == 49


def test_dropout_in_synthetic(tmp_path):
    p = tmp_path / "d.ulg"
    p.write_bytes(make_ulog(n=20, dropout_after=5))
    raw = _read(p)
    # pyulog stamps a dropout with the last timestamp seen before it (sensor_gyro.1's, +20 µs)
    t_last = (1_000_000 + 4000 * 5 + 20) * 1e-6
    assert raw.meta["dropouts"] == [{"time": pytest.approx(t_last), "duration_s": 0.025}]


def test_corrupt_header_is_reported_and_rest_read(tmp_path):
    data = bytearray(make_ulog(n=100))
    bounds = message_boundaries(bytes(data))
    victim = bounds[len(bounds) // 2]
    data[victim:victim + 3] = b"\x00\x00\x00"  # type 0, size 0: corrupt (no sync marker follows)
    p = tmp_path / "c.ulg"
    p.write_bytes(bytes(data))
    with pytest.warns(DataLossWarning, match=rf"byte {victim}"):
        raw = read_ulog(p)
    assert 0 < len(raw.streams["vehicle_attitude.0"]) <= 100


@pytest.mark.parametrize("content,match", [
    (b"", "shorter than the 16-byte header"),
    (MAGIC, "shorter than the 16-byte header"),
    (b"\xa3\x95\x80" + bytes(100), "header magic is wrong"),
])
def test_not_a_ulog(tmp_path, content, match):
    p = tmp_path / "x.ulg"
    p.write_bytes(content)
    with pytest.raises(LogFormatError, match=match) as exc:
        read_ulog(p)
    assert "\n" not in str(exc.value) and str(p) in str(exc.value)


def test_unknown_incompat_flag_is_a_clean_error(tmp_path):
    p = tmp_path / "f.ulg"
    p.write_bytes(make_ulog(n=5, incompat0=0b10))
    with pytest.raises(LogFormatError, match="ncompatible flag") as exc:
        read_ulog(p)
    assert "\n" not in str(exc.value)


def test_header_only_file_reads_empty(tmp_path):
    p = tmp_path / "h.ulg"
    p.write_bytes(make_ulog(n=5)[:16])
    raw = _read(p)
    assert len(raw.streams) == 0 and raw.bytes_read == 16


def test_input_is_not_modified(tmp_path):
    p = tmp_path / "s.ulg"
    data = make_ulog(n=10, formats=["evil:evil2[60000] a;", "evil2:evil3[60000] b;", "evil3:uint8_t c;"],
                     extra_subs=[(0, 9, "evil")])
    p.write_bytes(data)
    _read(p)
    assert p.read_bytes() == data
