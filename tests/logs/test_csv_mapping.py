"""CSV reader and mapping profiles: canonical headers, user mapping files, unknown columns, selectors."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd
import pytest

from heliid.errors import DataLossWarning, HeliidError, LogFormatError
from heliid.logs import RawLog, apply_profile, build_flight, choose_profile, load_profile, read_log
from heliid.logs.mapping import resolve_stream


def _write_csv(path, df):
    path.write_text(df.to_csv(index=False), encoding="utf-8")  # pandas writes shortest round-trip floats
    return path


def test_canonical_csv_round_trip_bit_exact_split_into_tables(tmp_path):
    rng = np.random.default_rng(0)
    t = np.arange(500) / 100.0
    df = pd.DataFrame(
        {
            "time": t,
            "p": rng.standard_normal(500) * 1e-7,
            "phi": rng.standard_normal(500),
            "delta_col": rng.random(500),
            "flight_mode": rng.integers(0, 4, 500),
        }
    )
    path = _write_csv(tmp_path / "log.txt", df)  # the extension does not matter
    raw = read_log(path)
    assert raw.format == "csv"
    for c in df.columns:
        assert raw.streams["csv"][c].to_numpy().tobytes() == df[c].to_numpy().tobytes(), c
    tables = apply_profile(raw, choose_profile(raw))
    assert set(tables) == {"imu", "attitude", "actuators", "status"}
    assert list(tables["imu"].columns) == ["time", "p"]
    assert tables["status"]["flight_mode"].dtype.kind == "i"


def test_unknown_columns_without_mapping_is_one_line_error(tmp_path):
    path = tmp_path / "x.csv"
    path.write_text("time,gyro_x,gyro_y\n0,1,2\n0.01,1,2\n")
    with pytest.raises(LogFormatError, match="'gyro_x', 'gyro_y' are not canonical") as exc:
        build_flight(path)
    assert "\n" not in str(exc.value)


def test_user_mapping_file_with_units_signs_and_time_column(tmp_path):
    t_us = np.arange(0, 2_000_000, 10_000)
    gyro = np.sin(t_us * 1e-6)
    path = tmp_path / "x.csv"
    pd.DataFrame({"ts_us": t_us, "gyro_x_dps": np.rad2deg(gyro), "gyro_z_dps": np.rad2deg(gyro)}).to_csv(
        path, index=False
    )
    prof = {
        "name": "mine",
        "format": "csv",
        "reader_options": {"time_column": "ts_us", "time_scale": 1e-6},
        "channels": {
            "p": {"table": "imu", "stream": "csv", "field": "gyro_x_dps", "scale": np.pi / 180},
            "r": {"table": "imu", "stream": "csv", "field": "gyro_z_dps", "scale": -np.pi / 180},
        },
    }
    (tmp_path / "mine.json").write_text(json.dumps(prof))
    flight = build_flight(path, profile=tmp_path / "mine.json")
    imu = flight.tables["imu"]
    assert np.allclose(imu["time"], t_us * 1e-6) and np.allclose(imu["p"], gyro) and np.allclose(imu["r"], -gyro)
    assert flight.meta["profile"] == "mine" and "uniform" in flight.tables


def test_csv_damage_is_reported_with_line_numbers(tmp_path):
    path = tmp_path / "x.csv"
    path.write_text("time,p\n0,1\n0.01,abc\n0.02,3,4\n0.03,4\n0.04,")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        raw = read_log(path)
    msgs = [str(x.message) for x in w if issubclass(x.category, DataLossWarning)]
    assert any("line 4" in m and "wrong number of fields" in m for m in msgs)
    assert any("not numbers" in m for m in msgs) and any("incomplete" in m for m in msgs)
    s = raw.streams["csv"]
    assert s["time"].tolist() == [0, 0.01, 0.03] and np.isnan(s["p"][1])


@pytest.mark.parametrize(
    "text,match",
    [
        ("", "empty"),
        ("time\n0\n", "header"),
        ("1,2\n3,4\n", "not a log format"),
        ("a,b\n1,2\n", "no time column"),
        ("time,p,p\n0,1,2\n", "duplicate"),
    ],
)
def test_bad_csv_is_a_clean_error(tmp_path, text, match):
    path = tmp_path / "x.csv"
    path.write_text(text)
    with pytest.raises(LogFormatError, match=match):
        fmt = "csv" if match in ("header",) else None
        build_flight(path, format=fmt)


def _raw():
    t = np.arange(10) * 0.1
    return RawLog(
        "ulog",
        {
            "sensor_gyro.0": pd.DataFrame({"time": t, "x": t}),
            "sensor_gyro.1": pd.DataFrame({"time": t, "x": 2 * t}),
            "att": pd.DataFrame({"time": t[:5], "q0": np.ones(5)}),
        },
        meta={"stream_types": {"att": "px4/vehicle_attitude"}},
    )


def test_selectors_alternatives_tables_and_notes():
    raw = _raw()
    assert resolve_stream(raw, "sensor_gyro.*") == "sensor_gyro.0"
    assert resolve_stream(raw, "type:px4/vehicle_attitude") == "att" and resolve_stream(raw, "nope") is None
    notes = []
    prof = {
        "name": "t",
        "channels": {
            "p": [
                {"table": "imu", "stream": "missing", "field": "x"},
                {"table": "imu", "stream": "sensor_gyro.1", "field": "x", "scale": 2.0, "offset": 1.0},
            ],
            "q": {"table": "imu", "stream": "att", "field": "q0"},
            "r": {"table": "imu", "stream": "sensor_gyro.0", "field": "nope"},
        },
    }
    tables = apply_profile(raw, prof, notes)
    assert np.allclose(tables["imu"]["p"], 4 * np.arange(10) * 0.1 + 1.0)
    assert "imu.att" in tables and len(tables["imu.att"]) == 5  # another stream: its own table, own time base
    assert len(notes) == 1 and "channel r" in notes[0]


def test_transforms_by_name_from_the_registry():
    from heliid.logs.transforms import TRANSFORMS

    assert "deg_to_rad" in TRANSFORMS
    raw = RawLog("x", {"s": pd.DataFrame({"time": [0.0, 1.0], "yaw_deg": [90.0, 180.0]})})
    prof = {
        "name": "t",
        "channels": {"psi": {"table": "attitude", "stream": "s", "fields": ["yaw_deg"], "transform": "deg_to_rad"}},
    }
    assert np.allclose(apply_profile(raw, prof)["attitude"]["psi"], [np.pi / 2, np.pi])
    with pytest.raises(HeliidError, match="unknown transform"):
        apply_profile(raw, {"name": "t", "channels": {"psi": {"stream": "s", "fields": ["yaw_deg"], "transform": "x"}}})


@pytest.mark.parametrize(
    "bad,match",
    [
        ({"channels": {"nope": {"stream": "s", "field": "x"}}}, "not canonical"),
        ({"channels": {"p": {"stream": "s"}}}, "exactly one"),
        ({"channels": {"p": {"stream": "s", "fields": ["a"]}}}, "transform"),
        ({"channels": {"p": {"stream": "s", "field": "a", "scale": "2"}}}, "number"),
        ({"channels": {}}, "maps no channels"),
    ],
)
def test_profile_validation(bad, match):
    with pytest.raises(HeliidError, match=match):
        load_profile(bad)


def test_shipped_profiles_load_and_reference_canonical_channels():
    from heliid.logs import list_profiles

    names = list_profiles()
    assert {"onboard", "csv", "heliid_mcap", "ros2"} <= set(names)
    for n in names:
        assert load_profile(n)["name"] == n
