"""SimResult: a simulated flight's tables (one DataFrame per rate group), metadata, segments and failure.

Tables use the canonical channel names of ``logs_schema/channels.json`` (SI units, radians):

- ``imu`` time, p, q, r, ax, ay, az (gyro and specific force, body axes, with noise and bias)
- ``attitude`` time, phi, theta, psi (psi wrapped to [-pi, pi))
- ``gps`` time, pos_n, pos_e, pos_d, vel_n, vel_e, vel_d, height (RTK, NED; height = -pos_d)
- ``velocity`` time, u, v, w: body velocity estimate, GPS velocity rotated by the latest attitude sample
- ``actuators`` time, delta_lat, delta_lon, delta_ped, delta_col: what was commanded (controller plus
  excitation, after the limits), at the controller rate
- ``excitation`` time, exc_lat, exc_lon, exc_ped, exc_col: the manoeuvre's excitation the loop added to each
  command at those same ticks (before the limits; :func:`applied_excitation`, the loop's interpolation
  repeated exactly), the instrument of the frequency-domain identification (ArduPilot logs its SystemID
  injection likewise, SIDD.Targ)
- ``wind`` time, wind_n, wind_e, wind_d: the anemometer (only when the wind field has one)
- ``truth`` time, the 23 model states (``STATE_NAMES``), height, vel_n, vel_e, vel_d, ax, ay, az, wind_n,
  wind_e, wind_d: the true values, never seen by the controller
- ``controller`` time, the controller's ``log_channels``, ``ref_<channel>`` for the reference it was given
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from heliid.sim.controller import INPUT_NAMES, REF_CHANNELS

TRUTH_EXTRA = ["height", "vel_n", "vel_e", "vel_d", "ax", "ay", "az", "wind_n", "wind_e", "wind_d"]
MEASURED_TABLES = ("imu", "attitude", "gps", "velocity", "actuators", "excitation", "wind")
EXCITATION_NAMES = ["exc_lat", "exc_lon", "exc_ped", "exc_col"]


@dataclass
class SimResult:
    """One simulated flight. ``failure`` is None or {"time": s, "cause": text} (the flight ended there)."""

    tables: dict[str, pd.DataFrame]
    meta: dict[str, Any]
    segments: list[dict[str, Any]] = field(default_factory=list)
    failure: dict[str, Any] | None = None

    @property
    def failed(self) -> bool:
        return self.failure is not None

    @property
    def duration_s(self) -> float:
        """Simulated time actually flown (up to the failure, if any)."""
        t = self.tables["truth"]["time"]
        if self.failure is not None:
            return float(self.failure["time"])
        return float(t.iloc[-1] + 1.0 / self.meta["sensors"]["truth_hz"]) if len(t) else 0.0

    def to_flight(self, uniform_hz: float = 200.0):
        """A :class:`heliid.logs.Flight` with the measured tables, truth, controller and a ``uniform`` table."""
        import heliid.logs as logs

        tables = {k: v for k, v in self.tables.items()}
        make_uniform = getattr(logs, "make_uniform", None)
        if make_uniform is not None:
            uniform = make_uniform({k: v for k, v in tables.items() if k in MEASURED_TABLES}, rate_hz=uniform_hz)
        else:
            uniform = aligned_uniform(tables, uniform_hz)
        tables["uniform"] = uniform
        quality = []
        if self.failure is not None:
            quality.append({"kind": "simulation_failure", "t_start": self.failure["time"],
                            "t_end": self.failure["time"], "message": self.failure["cause"]})
        meta = {**self.meta, "failure": self.failure, "uniform_rate_hz": float(uniform_hz)}
        return logs.Flight(tables, meta, list(self.segments), quality)

    def summary(self) -> dict[str, Any]:
        """Figures for a one-screen summary (truth-based): deviation from the reference, RMS attitude, saturation."""
        tr = self.tables["truth"]
        ctrl = self.tables["controller"]
        out: dict[str, Any] = {"duration_s": self.duration_s, "failed": self.failed,
                               "failure": self.failure}
        if len(tr) and len(ctrl):
            ref = np.column_stack([np.interp(tr["time"], ctrl["time"], ctrl[f"ref_{c}"]) for c in
                                   ("pos_n", "pos_e", "pos_d")])
            dev = tr[["pos_n", "pos_e", "pos_d"]].to_numpy() - ref
            out["max_deviation_m"] = float(np.max(np.linalg.norm(dev, axis=1)))
            out["max_horizontal_deviation_m"] = float(np.max(np.linalg.norm(dev[:, :2], axis=1)))
            out["max_vertical_deviation_m"] = float(np.max(np.abs(dev[:, 2])))
        for a in ("phi", "theta", "psi"):
            if len(tr):
                x = np.unwrap(tr[a].to_numpy()) if a == "psi" else tr[a].to_numpy()
                out[f"rms_{a}_deg"] = float(np.degrees(np.std(x)))  # about the flight's mean attitude
            else:
                out[f"rms_{a}_deg"] = math.nan
        act = self.tables["actuators"]
        lo, hi = np.asarray(self.meta["u_min"]), np.asarray(self.meta["u_max"])
        if len(act):
            u = act[INPUT_NAMES].to_numpy()
            sat = (u <= lo + 1e-12) | (u >= hi - 1e-12)
            dt = 1.0 / self.meta["controller"]["rate_hz"]
            out["saturation_s"] = {n: float(sat[:, j].sum() * dt) for j, n in enumerate(INPUT_NAMES)}
        return out


def _interp_angle(t_new, t, a):
    return (np.interp(t_new, t, np.unwrap(a)) + math.pi) % (2 * math.pi) - math.pi


def aligned_uniform(tables: dict[str, pd.DataFrame], rate_hz: float = 200.0) -> pd.DataFrame:
    """Measured channels on one grid k / rate_hz by simple aligned (linear) sampling; no anti-aliasing.

    Used only until ``heliid.logs.make_uniform`` is available. The grid spans the time all streams cover.
    """
    streams = [tables[k] for k in MEASURED_TABLES if k in tables and len(tables[k])]
    if not streams:
        return pd.DataFrame({"time": np.zeros(0)})
    lo = max(df["time"].iloc[0] for df in streams)
    hi = min(df["time"].iloc[-1] for df in streams)
    grid = np.arange(math.ceil(lo * rate_hz - 1e-9), math.floor(hi * rate_hz + 1e-9) + 1) / rate_hz
    cols: dict[str, np.ndarray] = {"time": grid}
    for name in MEASURED_TABLES:
        df = tables.get(name)
        if df is None or len(df) == 0:
            continue
        t = df["time"].to_numpy()
        for c in df.columns:
            if c == "time" or c in cols:
                continue
            y = df[c].to_numpy()
            cols[c] = _interp_angle(grid, t, y) if c == "psi" else np.interp(grid, t, y)
    return pd.DataFrame(cols)


def _frame(a: np.ndarray, names: list[str]) -> pd.DataFrame:
    return pd.DataFrame(a, columns=names, copy=False)


def body_velocity(gps: pd.DataFrame, att: pd.DataFrame) -> pd.DataFrame:
    """u, v, w = R_nb^T [vel_n, vel_e, vel_d] with the latest attitude sample at each GPS time (eq. 1-2)."""
    t = gps["time"].to_numpy()
    if len(att) == 0 or len(t) == 0:
        return pd.DataFrame({"time": t, "u": np.full(len(t), np.nan), "v": np.full(len(t), np.nan),
                             "w": np.full(len(t), np.nan)})
    idx = np.clip(np.searchsorted(att["time"].to_numpy(), t, side="right") - 1, 0, len(att) - 1)
    phi, th, psi = (att[c].to_numpy()[idx] for c in ("phi", "theta", "psi"))
    vn, ve, vd = (gps[c].to_numpy() for c in ("vel_n", "vel_e", "vel_d"))
    cf, sf, ct, st, cp, sp = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    u = ct * cp * vn + ct * sp * ve - st * vd
    v = (sf * st * cp - cf * sp) * vn + (sf * st * sp + cf * cp) * ve + sf * ct * vd
    w = (cf * st * cp + sf * sp) * vn + (cf * st * sp - sf * cp) * ve + cf * ct * vd
    return pd.DataFrame({"time": t, "u": u, "v": v, "w": w})


def applied_excitation(times, excitation: np.ndarray, excitation_dt: float) -> np.ndarray:
    """The excitation (n, 4) the compiled loop adds to the commands at controller times ``times`` (s).

    The loop's own arithmetic (``heliid.sim._loop._grid_pos`` on the excitation with its appended zero row):
    s = t / dt; row 0 at or before s = 0; linear interpolation between rows i and i + 1 inside; zero from the
    appended row on. Elementwise IEEE operations in the same order, so the values are bit for bit those
    applied (tested against an open-loop flight with zero commands).
    """
    t = np.asarray(times, dtype=np.float64)
    exc = np.vstack([np.ascontiguousarray(excitation, dtype=np.float64).reshape(-1, 4), np.zeros((1, 4))])
    n = exc.shape[0]
    s = t / float(excitation_dt)
    out = np.zeros((len(t), 4))
    inside = (s > 0.0) & (s < n - 1)
    i = s[inside].astype(np.int64)
    f = (s[inside] - i)[:, None]
    out[inside] = exc[i] + f * (exc[i + 1] - exc[i])
    out[s <= 0.0] = exc[0]
    return out


def build_tables(raw, state_names, log_channels, excitation: np.ndarray | None = None,
                 excitation_dt: float | None = None) -> dict[str, pd.DataFrame]:
    """DataFrames from the loop's arrays (heliid.sim.engine.RawFlight); with the manoeuvre's ``excitation``
    grid (rad, 4 columns, step ``excitation_dt`` s) also the ``excitation`` table at the actuator times."""
    t = {
        "imu": _frame(raw.imu, ["time", "p", "q", "r", "ax", "ay", "az"]),
        "attitude": _frame(raw.attitude, ["time", "phi", "theta", "psi"]),
    }
    gps = _frame(raw.gps, ["time", "pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d"])
    gps["height"] = -gps["pos_d"]
    t["gps"] = gps
    t["velocity"] = body_velocity(gps, t["attitude"])
    t["actuators"] = _frame(raw.actuators, ["time", *INPUT_NAMES])
    if excitation is not None:
        ta = raw.actuators[:, 0]
        t["excitation"] = _frame(np.column_stack([ta, applied_excitation(ta, excitation, excitation_dt)]),
                                 ["time", *EXCITATION_NAMES])
    if raw.wind is not None:
        t["wind"] = _frame(raw.wind, ["time", "wind_n", "wind_e", "wind_d"])
    t["truth"] = _frame(raw.truth, ["time", *state_names, *TRUTH_EXTRA])
    t["controller"] = _frame(raw.controller, ["time", *log_channels, *[f"ref_{c}" for c in REF_CHANNELS]])
    return t
