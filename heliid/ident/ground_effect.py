"""Ground effect from take-off, landing and low-hover data: thrust ratio versus hub height, and ge_scale.

The model's law (heliid.model.dynamics.ground_effect_factor, Hayden's fit as ERRATA asks) scales the
induced velocity at the disc, ``v_disc = k(z) v_OGE`` with ``k = 1 - ge_scale (1 - k_H(z/R))`` and
``k_H = 0.9926 / (0.9926 + 0.03794 (2R/z)^2)``, z the hub height ``height + l_hg cos(phi) cos(theta)``.
At a given collective, less induced velocity means more thrust (blade element, eq. 8).

Method (an equation-error fit on the vertical force, no simulation): for every airborne sample the model's
specific force ``az_model(x, u; ge_scale)`` (heliid.model.outputs) is evaluated at the *measured* state
(attitude, rates, body velocity, height, measured wind if logged) with the collective servo position
reconstructed from the recorded commands by the servo model, and compared with the accelerometer's
``az`` (specific force: forces other than gravity, so the measured motion needs no differentiating).
``ge_scale`` (and an accelerometer bias, when the data span enough heights to tell them apart) follow by
Gauss-Newton least squares, with Cramer-Rao bounds corrected for coloured residuals.

The measured thrust ratio reported per height bin is ``T_meas / T_OGE`` at the same collective and
state, with ``T_meas = T_model - m (az_meas - az_model) / (cos a_s cos b_s)`` and ``T_OGE`` the model's thrust
with ground effect switched off; beside it, the model's ratio at the fitted scale.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from heliid.errors import IdentificationError
from heliid.ident.time import regress, smooth_derivative
from heliid.ident.verify import flight_table

__all__ = ["GroundEffectResult", "fit_ground_effect", "ground_effect_samples"]

STATE_COLS = ("pos_n", "pos_e", "pos_d", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r")


@dataclass
class GroundEffectResult:
    ge_scale: float
    cr: float
    az_bias: float
    az_bias_cr: float
    correlation: float
    table: list[dict[str, float]]        # per z/R bin: n, measured ratio (mean, std), model ratio
    n_samples: int
    z_over_R_range: tuple[float, float]
    notes: list[str] = field(default_factory=list)

    @property
    def cr_percent(self) -> float:
        return 100.0 * self.cr / abs(self.ge_scale) if self.ge_scale else float("inf")


def _az_and_thrust(X, U, Wn, pvec):
    from heliid.model import OUTPUT_NAMES, outputs

    out = np.zeros(len(OUTPUT_NAMES))
    iT, iaz, ik = OUTPUT_NAMES.index("thrust"), OUTPUT_NAMES.index("az"), OUTPUT_NAMES.index("k_ground")
    res = np.zeros((len(X), 3))
    for k in range(len(X)):
        outputs(X[k], U[k], Wn[k], pvec, out)
        res[k] = out[iT], out[iaz], out[ik]
    return res


def ground_effect_samples(flights: Sequence[Any], params: Any, segments=None, ground_margin_m: float = 0.05,
                          z_max_over_R: float = 3.0, rate_hz: float = 50.0, smooth_s: float = 1.0
                          ) -> dict[str, np.ndarray]:
    """Airborne samples below z_max_over_R: measured state X (N, 23), commands U, NED wind, az, z_hub/R."""
    from heliid.ident.greybox import _servo_states

    Xs, Us, Ws, azs, zs = [], [], [], [], []
    for fi, f in enumerate(flights):
        df = flight_table(f, rate_hz=None)
        if "pos_d" not in df and "height" in df:
            df = df.assign(pos_d=-df["height"])
        need = list(STATE_COLS) + ["az", "delta_lat", "delta_lon", "delta_ped", "delta_col"]
        missing = [c for c in need if c not in df]
        if missing:
            raise IdentificationError(f"flight {fi} lacks channel(s) {', '.join(missing)}")
        t = np.asarray(df["time"], float)
        dt = float(np.median(np.diff(t)))
        cmd = np.asarray(df[["delta_lat", "delta_lon", "delta_ped", "delta_col"]], float)
        servo = _servo_states(cmd, dt, params.servo_wn, params.servo_zeta, int(getattr(params, "servo_order", 2)))
        X = np.zeros((len(df), 23))
        X[:, :12] = np.asarray(df[list(STATE_COLS)], float)
        # position comes from GPS (10 Hz, cm noise): smooth it, since the ground-effect
        # factor is steep near the ground and height noise would bias it (errors in variables)
        X[:, :3], _ = smooth_derivative(X[:, :3], dt, smooth_s, polyorder=2)
        X[:, 15:19] = servo[:, :, 0]
        X[:, 19:23] = servo[:, :, 1]
        height = -X[:, 2]
        z_hub = height + params.l_hg * np.cos(X[:, 6]) * np.cos(X[:, 7])
        sel = (height > params.skid_height + ground_margin_m) & (z_hub / params.R_mr < z_max_over_R)
        if segments is not None:
            inseg = np.zeros(len(t), bool)
            for a, b in segments[fi]:
                inseg |= (t >= a) & (t <= b)
            sel &= inseg
        step = max(1, int(round(1.0 / (rate_hz * dt))))
        sel[np.arange(len(sel)) % step != 0] = False
        wind = np.asarray(df[["wind_n", "wind_e", "wind_d"]], float) if "wind_n" in df else np.zeros((len(df), 3))
        Xs.append(X[sel])
        Us.append(cmd[sel])
        Ws.append(wind[sel])
        azs.append(np.asarray(df["az"], float)[sel])
        zs.append(z_hub[sel] / params.R_mr)
    out = {"X": np.vstack(Xs), "U": np.vstack(Us), "W": np.vstack(Ws), "az": np.concatenate(azs),
           "z_over_R": np.concatenate(zs)}
    if len(out["az"]) < 20:
        raise IdentificationError(f"only {len(out['az'])} airborne samples below z/R = {z_max_over_R}: "
                                  "ground effect needs take-off, landing or low-hover data")
    return out


def fit_ground_effect(flights: Sequence[Any], params: Any, segments=None, estimate_bias: bool | str = "auto",
                      z_max_over_R: float = 3.0, n_bins: int = 8, max_iter: int = 10,
                      colored_lags: int = 25) -> GroundEffectResult:
    """Fit the model's ground-effect scale (and accelerometer bias) from airborne low-height samples."""
    d = ground_effect_samples(flights, params, segments, z_max_over_R=z_max_over_R)
    X, U, W, az, zr = d["X"], d["U"], d["W"], d["az"], d["z_over_R"]
    span = float(np.ptp(zr))
    if estimate_bias == "auto":
        estimate_bias = span > 0.3
    notes = []
    if not estimate_bias:
        notes.append(f"accelerometer bias not estimated (taken as zero); hub heights span {span:.2f} R")
    s = float(params.ge_scale) if params.ge_scale > 0 else 1.0
    bias = 0.0
    for _ in range(max_iter):
        base = _az_and_thrust(X, U, W, params.replace(ge_scale=s).to_vector())
        h = 1e-4
        pert = _az_and_thrust(X, U, W, params.replace(ge_scale=s + h).to_vector())
        dz = (pert[:, 1] - base[:, 1]) / h
        resid = az - base[:, 1]
        # outliers (lift-off and touch-down transients, where the skids and GPS latency dominate): samples
        # more than 4 robust sigmas (1.4826 MAD) from the median residual are left out of this iteration
        med = np.median(resid - bias)
        mad = 1.4826 * np.median(np.abs(resid - bias - med))
        keep = np.abs(resid - bias - med) < 4.0 * max(mad, 1e-9)
        cols = [dz, np.ones_like(dz)] if estimate_bias else [dz]
        names = ["d_ge_scale", "bias"] if estimate_bias else ["d_ge_scale"]
        A_ = np.column_stack(cols)[keep]
        fit = regress(A_, resid[keep] - (0.0 if estimate_bias else bias), names, colored_lags)
        s += float(fit.theta[0])
        if estimate_bias:
            bias = float(fit.theta[1])
        if abs(fit.theta[0]) < 1e-6:
            break
    base = _az_and_thrust(X, U, W, params.replace(ge_scale=s).to_vector())
    oge = _az_and_thrust(X, U, W, params.replace(ge_scale=0.0).to_vector())
    ca = np.cos(X[:, 12]) * np.cos(X[:, 13])
    t_meas = base[:, 0] - params.mass * ((az - bias) - base[:, 1]) / ca
    ratio_meas = t_meas / oge[:, 0]
    ratio_model = base[:, 0] / oge[:, 0]
    edges = np.linspace(zr.min(), zr.max(), n_bins + 1)
    table = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (zr >= a) & (zr <= b)
        if m.sum() < 3:
            continue
        table.append({"z_over_R_low": float(a), "z_over_R_high": float(b), "n": int(m.sum()),
                      "ratio_measured": float(np.mean(ratio_meas[m])), "ratio_std": float(np.std(ratio_meas[m])),
                      "ratio_model": float(np.mean(ratio_model[m]))})
    cr = float(fit.cr[0])
    corr = float(fit.cov[0, 1] / np.sqrt(fit.cov[0, 0] * fit.cov[1, 1])) if estimate_bias else 0.0
    if (~keep).any():
        notes.append(f"{int((~keep).sum())} of {len(keep)} samples rejected as outliers (> 4 robust sigma)")
    return GroundEffectResult(s, cr, bias, float(fit.cr[1]) if estimate_bias else 0.0, corr, table, len(az),
                              (float(zr.min()), float(zr.max())), notes)
