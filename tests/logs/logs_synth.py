"""Synthetic canonical tables with known content, shared by the logs tests."""

from __future__ import annotations

import numpy as np
import pandas as pd


def make_tables(seed: int = 0, duration_s: float = 4.0, imu_hz: float = 500.0, gps_hz: float = 10.0):
    """Canonical tables with random content (known truth for round trips); several dtypes."""
    rng = np.random.default_rng(seed)
    ti = np.arange(int(duration_s * imu_hz)) / imu_hz
    tg = np.arange(int(duration_s * gps_hz)) / gps_hz
    imu = pd.DataFrame({"time": ti, **{c: rng.standard_normal(len(ti)) for c in ("p", "q", "r", "ax", "ay", "az")}})
    att = pd.DataFrame(
        {"time": ti[::2], **{c: 0.1 * rng.standard_normal(len(ti[::2])) for c in ("phi", "theta", "psi")}}
    )
    gps = pd.DataFrame(
        {
            "time": tg,
            **{c: rng.standard_normal(len(tg)) for c in ("pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d")},
        }
    )
    act = pd.DataFrame(
        {
            "time": ti[::5],
            **{
                c: 0.05 * rng.standard_normal(len(ti[::5]))
                for c in ("delta_lat", "delta_lon", "delta_ped", "delta_col")
            },
        }
    )
    status = pd.DataFrame(
        {
            "time": tg,
            "flight_mode": rng.integers(0, 3, len(tg)).astype(np.int16),
            "armed": rng.random(len(tg)) > 0.5,
            "vbat32": rng.random(len(tg)).astype(np.float32),
        }
    )
    return {"imu": imu, "attitude": att, "gps": gps, "actuators": act, "status": status}
