"""End to end on the real public logs: `heliid import-log` gives a flight folder with canonical tables whose
values agree with pyulog's and pymavlink's own parse (pyulog's own quaternion -> Euler, pymavlink's ATT).

The files live in ../shared/data/real-logs/{ulog,dataflash} (SOURCES.md); never copied into the repository.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real-logs"
ULOGS = sorted((REAL / "ulog").glob("*.ulg")) if (REAL / "ulog").is_dir() else []
BINS = sorted((REAL / "dataflash").glob("*.bin")) if (REAL / "dataflash").is_dir() else []
FILES = ULOGS + BINS
pytestmark = pytest.mark.skipif(not FILES, reason=f"real logs not found in {REAL}/ulog and {REAL}/dataflash")


def _import(path: Path, out: Path):
    from click.testing import CliRunner

    from heliid.cli.main import cli
    from heliid.logs import read_flight

    result = CliRunner().invoke(cli, ["import-log", str(path), "--out", str(out)])
    assert result.exit_code == 0, result.output
    return read_flight(out)


_CACHE: dict[Path, tuple] = {}


def _imported(path: Path, tmp_path_factory):
    if path not in _CACHE:
        out = tmp_path_factory.mktemp("flights") / path.stem
        _CACHE[path] = (path, out, _import(path, out))
    return _CACHE[path]


@pytest.fixture(scope="module", params=FILES, ids=[p.name for p in FILES])
def imported(request, tmp_path_factory):
    return _imported(request.param, tmp_path_factory)


@pytest.fixture(scope="module", params=ULOGS, ids=[p.name for p in ULOGS])
def imported_ulog(request, tmp_path_factory):
    return _imported(request.param, tmp_path_factory)


@pytest.fixture(scope="module", params=BINS, ids=[p.name for p in BINS])
def imported_bin(request, tmp_path_factory):
    return _imported(request.param, tmp_path_factory)


def test_flight_folder_has_canonical_tables(imported):
    path, out, flight = imported
    side = json.loads((out / "flight.json").read_text())
    assert side["meta"]["format"] == ("ulog" if path.suffix == ".ulg" else "dataflash")
    assert side["meta"]["profile"] == ("px4" if path.suffix == ".ulg" else "ardupilot_plane")
    assert {"attitude", "gps", "uniform"} <= set(flight.tables)
    if path.name != "arduplane_manual.bin":  # that log has no IMU records (a MANUAL-mode plane log)
        assert {"p", "q", "r", "ax", "ay", "az"} <= set(flight.tables["imu"].columns)
    for name, df in flight.tables.items():
        t = df["time"].to_numpy()
        assert np.isfinite(t).all() and len(df) > 0, name
    assert side["meta"]["source"]["sha256"] and side["meta"]["source"]["bytes_read"] > 0


def test_ulog_attitude_equals_pyulogs_own_euler_angles(imported_ulog):
    path, out, flight = imported_ulog
    from pyulog import ULog
    from pyulog.px4 import PX4ULog

    with contextlib.redirect_stdout(io.StringIO()):
        u = ULog(str(path), ["vehicle_attitude"])
    PX4ULog(u).add_roll_pitch_yaw()
    d = u.get_dataset("vehicle_attitude").data
    att = flight.tables["attitude"]
    t0 = flight.meta.get("time_origin_s") or 0.0
    t_ref = (d["timestamp_sample"] if "timestamp_sample" in d else d["timestamp"]) * 1e-6 - t0
    np.testing.assert_allclose(att["time"], t_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(att["phi"], d["roll"], atol=2e-6)
    np.testing.assert_allclose(att["theta"], d["pitch"], atol=2e-6)
    dpsi = np.angle(np.exp(1j * (att["psi"].to_numpy() - d["yaw"])))
    assert np.abs(dpsi).max() < 2e-6


def test_ulog_rates_and_position_equal_pyulog(imported_ulog):
    path, out, flight = imported_ulog
    from pyulog import ULog

    with contextlib.redirect_stdout(io.StringIO()):
        u = ULog(str(path), ["sensor_combined", "vehicle_local_position"])
    sc = u.get_dataset("sensor_combined").data
    np.testing.assert_array_equal(flight.tables["imu"]["q"], sc["gyro_rad[1]"].astype(np.float64))
    np.testing.assert_array_equal(flight.tables["imu"]["az"], sc["accelerometer_m_s2[2]"].astype(np.float64))
    lp = u.get_dataset("vehicle_local_position").data
    np.testing.assert_array_equal(flight.tables["gps"]["pos_d"], lp["z"].astype(np.float64))
    np.testing.assert_array_equal(flight.tables["height"]["height"], -lp["z"].astype(np.float64))


def test_dataflash_attitude_and_ekf_equal_pymavlink(imported_bin):
    path, out, flight = imported_bin
    from test_dataflash import pymavlink_parse

    ref = pymavlink_parse(path)
    att = flight.tables["attitude"]
    np.testing.assert_allclose(att["phi"], np.deg2rad(ref["ATT"]["Roll"]), rtol=1e-15, atol=0)
    np.testing.assert_allclose(att["theta"], np.deg2rad(ref["ATT"]["Pitch"]), rtol=1e-15, atol=0)
    yaw = np.deg2rad(ref["ATT"]["Yaw"])
    np.testing.assert_allclose(np.cos(att["psi"]), np.cos(yaw), atol=1e-12)
    np.testing.assert_allclose(np.sin(att["psi"]), np.sin(yaw), atol=1e-12)
    ekf = ref.get("XKF1[0]") or ref.get("NKF1")
    np.testing.assert_array_equal(flight.tables["gps"]["vel_n"], np.asarray(ekf["VN"], dtype=np.float64))
    np.testing.assert_array_equal(flight.tables["gps"]["pos_d"], np.asarray(ekf["PD"], dtype=np.float64))
    modes = [s for s in flight.segments if s["kind"] == "flight_mode"]
    assert [s["mode"] for s in modes] == ["MANUAL"] * len(ref["MODE"]["Mode"])


@pytest.mark.skipif(not (REAL / "dataflash" / "arduplane_truncated_64k.bin").exists(),
                    reason="arduplane_truncated_64k.bin not in ../shared/data/real-logs/dataflash")
def test_truncated_dataflash_import_reports_the_cut(tmp_path_factory):
    path, out, flight = _imported(REAL / "dataflash" / "arduplane_truncated_64k.bin", tmp_path_factory)
    side = json.loads((out / "flight.json").read_text())
    assert side["meta"]["source"]["bytes_read"] < side["meta"]["source"]["size_bytes"]
    assert any("truncated" in q["message"] for q in side["quality"]), side["quality"]
    assert len(flight.tables["actuators"]) == 23  # every RCOU record before the cut
