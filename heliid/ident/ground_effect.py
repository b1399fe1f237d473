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
``ge_scale`` and one accelerometer bias per flight follow by Gauss-Newton least squares, with Cramer-Rao
bounds corrected for coloured residuals.

Two things decide whether that answer is right (docs/identification-time.md, "Ground effect"):

- Height and vertical speed come from the flight-path reconstruction (GPS fused with the accelerometers,
  :func:`heliid.ident.greybox.reconstruct_flight_path`), not from the GPS as logged (smoothed over 1 s): the
  ground-effect factor changes by ~4 % per cm of hub height near z = 0.6 R, so the GPS noise is an
  errors-in-variables problem (on the height-step flights of the tests: error rms 1.4 % -> 0.8 %). Its
  effect on the estimate does not show in the residuals; the bounds get it from refits with redrawn GPS
  noise (``gps_draws``).
- ge_scale and the accelerometer bias separate only when the data span hub heights: at one height the
  ground effect is a constant offset in az, exactly what a bias is. Flights for this fit should take off,
  hover at several heights (steps from z ~ 0.6 R up to 2-3 R, where ground effect fades) and land; a flight
  spanning less than ``min_span_R`` is refused with a one-line error instead of a biased answer (unless
  ``estimate_bias=False`` says the bias is known to be zero), and a strong ge_scale/bias correlation is
  noted in the result.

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
    az_bias: float                       # accelerometer z bias of the first flight (m/s^2), 0 if not estimated
    az_bias_cr: float
    correlation: float                   # of ge_scale with the (first flight's) bias estimate
    table: list[dict[str, float]]        # per z/R bin: n, measured ratio (mean, std), model ratio
    n_samples: int
    z_over_R_range: tuple[float, float]
    notes: list[str] = field(default_factory=list)
    az_biases: list[float] = field(default_factory=list)      # per flight (m/s^2)
    az_biases_cr: list[float] = field(default_factory=list)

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


def _gps_fix_rows(flight: Any, df) -> tuple[np.ndarray, float, float] | None:
    """Rows of ``df`` holding the GPS fixes (their latency-corrected instants, as :func:`flight_path_table`
    takes them) and the fixes' 1-sigma position and velocity noise; None when the flight has no raw GPS table."""
    from heliid.ident.verify import sensor_latencies

    gps = (getattr(flight, "tables", None) or {}).get("gps")
    if gps is None or "time" not in gps:
        return None
    sens = (getattr(flight, "meta", None) or {}).get("sensors") or {}

    def fig(k, default):
        v = sens.get(k)
        return float(v) if isinstance(v, (int, float)) and v > 0 else default

    t = np.asarray(df["time"], float)
    dt = float(np.median(np.diff(t)))
    gt = np.asarray(gps["time"], float) - sensor_latencies(flight)["gps"]
    gt = gt[(gt >= t[0] - 0.5 * dt) & (gt <= t[-1] + 0.5 * dt)]
    rows = np.unique(np.clip(np.round((gt - t[0]) / dt).astype(np.int64), 0, len(t) - 1))
    if sens.get("noise") is False:  # a simulated flight with perfect sensors
        return rows, 0.0, 0.0
    return rows, fig("gps_pos_noise_m", 0.05), fig("gps_vel_noise_m_s", 0.05)


def _flight_states(f: Any, fi: int, params: Any, flight_path: bool, smooth_s: float):
    """(time, state X (n, 23), commands, NED wind, az, note) of one flight at its table rate."""
    from heliid.ident.greybox import _servo_states, flight_path_table

    df = flight_table(f, rate_hz=None)
    smooth, note = True, None
    if flight_path:
        df, why = flight_path_table(f, df)
        smooth = why is not None
        if why:
            note = f"flight {fi}: {why}; position smoothed over {smooth_s:g} s (biased near the ground)"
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
    if smooth:  # GPS as logged (10 Hz, cm noise): smoothed; still biased (errors in variables, module doc)
        X[:, :3], _ = smooth_derivative(X[:, :3], dt, smooth_s, polyorder=2)
    X[:, 15:19] = servo[:, :, 0]
    X[:, 19:23] = servo[:, :, 1]
    wind = np.asarray(df[["wind_n", "wind_e", "wind_d"]], float) if "wind_n" in df else np.zeros((len(df), 3))
    return t, X, cmd, wind, np.asarray(df["az"], float), note


def _redrawn_flight_path(f: Any, df, fix, rows: np.ndarray, rng) -> np.ndarray:
    """Position and body velocity (len(rows), 6) of the flight-path reconstruction after one more draw of the
    GPS noise on the fixes (``fix`` from :func:`_gps_fix_rows`), at the table rows ``rows``."""
    from heliid.ident.greybox import flight_path_table

    idx, sp, sv = fix
    df = df.copy()
    for c, sd in (("pos_n", sp), ("pos_e", sp), ("pos_d", sp), ("vel_n", sv), ("vel_e", sv), ("vel_d", sv)):
        col = np.asarray(df[c], float).copy()
        col[idx] += sd * rng.standard_normal(len(idx))
        df[c] = col
    out, _ = flight_path_table(f, df)
    return np.asarray(out[["pos_n", "pos_e", "pos_d", "u", "v", "w"]], float)[rows]


def ground_effect_samples(flights: Sequence[Any], params: Any, segments=None, ground_margin_m: float = 0.05,
                          z_max_over_R: float = 3.0, rate_hz: float = 50.0, smooth_s: float = 1.0,
                          flight_path: bool = True) -> dict[str, Any]:
    """Airborne samples below z_max_over_R: measured state X (N, 23), commands U, NED wind, az, z_hub/R, the
    flight index and table row of each sample, and notes.

    flight_path : position and velocity from the flight-path reconstruction (GPS + accelerometers,
        :func:`heliid.ident.greybox.flight_path_table`); False, or a flight without the channels it needs,
        takes the GPS as logged with the position smoothed over ``smooth_s`` (noted: biased near the ground).
    """
    Xs, Us, Ws, azs, zs, ids, rows, notes = [], [], [], [], [], [], [], []
    for fi, f in enumerate(flights):
        t, X, cmd, wind, az, note = _flight_states(f, fi, params, flight_path, smooth_s)
        if note:
            notes.append(note)
        dt = float(np.median(np.diff(t)))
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
        Xs.append(X[sel])
        Us.append(cmd[sel])
        Ws.append(wind[sel])
        azs.append(az[sel])
        zs.append(z_hub[sel] / params.R_mr)
        ids.append(np.full(int(sel.sum()), fi))
        rows.append(np.flatnonzero(sel))
    out = {"X": np.vstack(Xs), "U": np.vstack(Us), "W": np.vstack(Ws), "az": np.concatenate(azs),
           "z_over_R": np.concatenate(zs), "flight": np.concatenate(ids), "rows": rows, "notes": notes,
           "reconstructed": flight_path and not notes}
    if len(out["az"]) < 20:
        raise IdentificationError(f"only {len(out['az'])} airborne samples below z/R = {z_max_over_R}: "
                                  "ground effect needs take-off, landing or low-hover data")
    return out


def _gauss_newton(X, U, W, az, B, params, s, max_iter, colored_lags, keep=None):
    """ge_scale and the bias columns B by Gauss-Newton on az; outliers re-selected each iteration unless
    ``keep`` is given. Returns (ge_scale, regression of the last step, bias per sample, keep)."""
    bias = np.zeros(len(az))
    fixed_keep = keep is not None
    names = ["d_ge_scale"] + [f"bias_{j}" for j in range(B.shape[1])]
    for _ in range(max_iter):
        base = _az_and_thrust(X, U, W, params.replace(ge_scale=s).to_vector())
        h = 1e-4
        pert = _az_and_thrust(X, U, W, params.replace(ge_scale=s + h).to_vector())
        dz = (pert[:, 1] - base[:, 1]) / h
        resid = az - base[:, 1]
        if not fixed_keep:
            # outliers (lift-off and touch-down transients, where the skids and GPS latency dominate): samples
            # more than 4 robust sigmas (1.4826 MAD) from the median residual are left out of this iteration
            med = np.median(resid - bias)
            mad = 1.4826 * np.median(np.abs(resid - bias - med))
            keep = np.abs(resid - bias - med) < 4.0 * max(mad, 1e-9)
        fit = regress(np.column_stack([dz, B])[keep], resid[keep], names, colored_lags)
        s += float(fit.theta[0])
        bias = B @ fit.theta[1:]
        if abs(fit.theta[0]) < 1e-6:
            break
    return s, fit, bias, keep


def fit_ground_effect(flights: Sequence[Any], params: Any, segments=None, estimate_bias: bool | str = "auto",
                      z_max_over_R: float = 3.0, n_bins: int = 8, max_iter: int = 10,
                      colored_lags: int = 25, flight_path: bool = True, min_span_R: float = 0.3,
                      gps_draws: int = 20, seed: int = 0) -> GroundEffectResult:
    """Fit the model's ground-effect scale and the accelerometer bias (one per flight) from airborne samples
    below ``z_max_over_R``.

    estimate_bias : "auto" (default) estimates the biases and refuses data whose hub heights span less than
        ``min_span_R`` rotor radii (ge_scale and a bias cannot be told apart there); True estimates them
        whatever the span; False takes them as zero (only right for a calibrated accelerometer; noted).
    flight_path : height and velocity from the flight-path reconstruction (see :func:`ground_effect_samples`).
    gps_draws : the Cramer-Rao bounds of the least squares see the accelerometer noise, not the error the GPS
        noise leaves in the reconstructed height and vertical speed (errors in variables: it moves the
        estimate without showing in the residuals). That part is estimated by refitting ``gps_draws`` times
        with one more draw of the GPS noise (the flight's recorded figures) added to the fixes before the
        reconstruction (seeded by ``seed``): the reconstruction is linear in the fixes, so the spread of those
        refits is, to first order, the spread the original noise causes. It is added to the covariance
        (0: least-squares bounds only; needs the raw GPS table, else noted).
    """
    d = ground_effect_samples(flights, params, segments, z_max_over_R=z_max_over_R, flight_path=flight_path)
    X, U, W, az, zr, fid = d["X"], d["U"], d["W"], d["az"], d["z_over_R"], d["flight"]
    if estimate_bias not in (True, False, "auto"):
        raise IdentificationError(f"estimate_bias must be True, False or 'auto', got {estimate_bias!r}")
    notes = list(d["notes"])
    flown = sorted(set(fid.tolist()))
    spans = {i: float(np.ptp(zr[fid == i])) for i in flown}
    if estimate_bias == "auto":
        short = [i for i in flown if spans[i] < min_span_R]
        if short:
            i = short[0]
            raise IdentificationError(
                f"flight {i}'s airborne samples span hub heights of only {spans[i]:.2f} R (< {min_span_R:g} R): "
                "ge_scale and the accelerometer bias cannot be told apart; fly take-off, hover steps and landing, "
                "or pass estimate_bias=False if the accelerometer bias is known to be zero")
        estimate_bias = True
    if not estimate_bias:
        notes.append("accelerometer bias not estimated (taken as zero); hub heights span "
                     + ", ".join(f"{spans[i]:.2f} R" for i in flown))
    # one bias column per flight: each flight (power cycle) has its own accelerometer bias
    B = np.column_stack([(fid == i).astype(float) for i in flown]) if estimate_bias else np.zeros((len(az), 0))
    s0 = float(params.ge_scale) if params.ge_scale > 0 else 1.0
    s, fit, bias, keep = _gauss_newton(X, U, W, az, B, params, s0, max_iter, colored_lags)
    theta = np.concatenate([[s], fit.theta[1:]])
    cov = np.array(fit.cov, float)
    tables = [flight_table(f, rate_hz=None) for f in flights] if d["reconstructed"] and gps_draws > 0 else []
    fixes = [_gps_fix_rows(f, df) for f, df in zip(flights, tables)]
    if fixes and all(fx is not None for fx in fixes) and any(fx[1] > 0 or fx[2] > 0 for fx in fixes):
        rng = np.random.default_rng(seed)
        draws = []
        Xd = X.copy()
        for _ in range(int(gps_draws)):
            Xd[:, :6] = np.vstack([_redrawn_flight_path(f, df, fx, d["rows"][fi], rng)
                                   for fi, (f, df, fx) in enumerate(zip(flights, tables, fixes))])
            sd, fd, _, _ = _gauss_newton(Xd, U, W, az, B, params, s, 3, colored_lags, keep)
            draws.append(np.concatenate([[sd], fd.theta[1:]]) - theta)
        draws = np.array(draws)
        cov = cov + draws.T @ draws / len(draws)
        notes.append(f"bounds include the GPS noise's effect through the reconstruction ({int(gps_draws)} draws): "
                     f"ge_scale {float(fit.cr[0]):.4f} -> {float(np.sqrt(cov[0, 0])):.4f}")
    elif gps_draws > 0 and not (fixes and all(fx is not None and fx[1] == fx[2] == 0 for fx in fixes)):
        notes.append("bounds exclude the GPS noise's effect on height and vertical speed (no reconstruction "
                     "from the raw GPS fixes): optimistic")
    crs = np.sqrt(np.diag(cov))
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
    biases = [float(v) for v in theta[1:]]
    biases_cr = [float(v) for v in crs[1:]]
    corr = float(cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1])) if estimate_bias else 0.0
    if abs(corr) > 0.9:
        notes.append(f"ge_scale and the accelerometer bias are correlated {corr:+.2f}: hover steps up to z/R 2-3 "
                     "would separate them")
    if (~keep).any():
        notes.append(f"{int((~keep).sum())} of {len(keep)} samples rejected as outliers (> 4 robust sigma)")
    return GroundEffectResult(s, float(crs[0]), biases[0] if biases else 0.0, biases_cr[0] if biases else 0.0, corr,
                              table, len(az), (float(zr.min()), float(zr.max())), notes, biases, biases_cr)
