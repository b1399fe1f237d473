"""E' (eq. 18) from gust-injection flights: the disturbance matrix of x' = A x + B u + E' V_wind.

Input: flights in which a fan or gust source is switched on and off (or swept) while an anemometer logs
the wind (``wind_n, wind_e, wind_d``, NED, m/s: the air's velocity). E' is the Jacobian with respect to
**body-axis** wind, so the measured wind is rotated into body axes with the measured attitude,
``V_body = R_nb(phi, theta, psi)^T V_ned`` (eq. 2), giving the channels ``u_wind, v_wind, w_wind``.

A and B are held at their identified values (MODEL.json); only E' (its free entries), nuisance biases and
initial states are estimated, two ways:

(a) ``"frequency"``: conditioned frequency responses from [controls, body wind] to the measured outputs
    (wind is one more input of the MISO conditioning, :func:`heliid.ident.frf.compute_frfs`), then the
    complex least-squares fit of ``C (jw I - A)^-1 E'`` to the wind columns, which is linear in E'.
    Only rate (and velocity) outputs are fitted when present: attitude angles are their integrals and
    their windowed FRFs carry leakage bias at low frequency despite high coherence.
    Points with coherence below 0.6 are dropped, each is weighted by its random error
    (``sigma = eps_r |T|``) inflated by ``sqrt(resolution / spacing)`` where grid points are closer than the
    longest window's Hann resolution ``4 pi / T_w`` (such points are not independent), and the covariance is
    scaled by the reduced chi-square when that exceeds 1. These bounds remain somewhat optimistic: the
    conditioned FRF's own bias of a few per cent (leakage, closed-loop correlation) is not in eps_r.
(b) ``"time"``: output error with the wind as extra inputs; the outputs are linear in E', so the
    Levenberg-Marquardt iterations of :class:`heliid.ident.time.OutputError` converge at once and the
    Cramer-Rao bounds are those of the weighted linear least squares. Windows re-initialise the state.

Which entries are free: by default the non-zero pattern of the physical model's E' (``linearize``) when
one is given, else every entry in the rows of states that are not pure kinematics. Entries in rows whose
state no output sees directly are only weakly identifiable from low-frequency gusts; fixing the
structural zeros is what keeps the estimate well posed.

No wind logged: :func:`require_wind` raises :class:`NoWindMeasurementError`, whose message says so in one
line and offers the physical model's ``df/dV_wind`` (``linearize(...).E``) instead of inventing one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import pandas as pd

from heliid.errors import IdentificationError
from heliid.ident.time import OutputError, as_structure
from heliid.ident.verify import VerificationResult, flight_table, verify

__all__ = ["WIND_BODY", "NoWindMeasurementError", "require_wind", "body_wind", "physical_e", "GustFit", "GustResult",
           "fit_e_time", "fit_e_frequency", "default_free", "identify_gust", "relative_frobenius"]

WIND_NED = ("wind_n", "wind_e", "wind_d")
WIND_BODY = ["u_wind", "v_wind", "w_wind"]
ATTITUDE_OUTPUTS = {"phi", "theta", "psi"}
KINEMATIC_STATES = {"phi", "theta", "psi", "yaw_int", "pos_n", "pos_e", "pos_d"}


class NoWindMeasurementError(IdentificationError):
    """The flight logs no wind: E' cannot be identified from it (use the physical model's instead)."""


def require_wind(table: pd.DataFrame, name: str = "flight") -> None:
    """Raise NoWindMeasurementError unless the table carries the NED anemometer channels with data."""
    missing = [c for c in WIND_NED if c not in table]
    if missing or not np.any(np.isfinite(np.asarray(table[list(WIND_NED)], float))):
        raise NoWindMeasurementError(
            "no wind measurement logged (wind_n/e/d), so E' cannot be identified from this flight; the physical "
            "model's df/dV_wind (heliid.ident.gust.physical_e, from heliid.model.linearize) is offered instead", name)


def body_wind(table: pd.DataFrame, relative: bool = False) -> pd.DataFrame:
    """Copy of the table with u_wind, v_wind, w_wind = R_nb^T [wind_n, wind_e, wind_d] (eq. 2).

    relative : subtract the measured body velocity (u, v, w), giving the air-relative velocity change
        that E' multiplies in a model without translational states (see :func:`identify_gust`).
    """
    from heliid.model import rotation_nb

    require_wind(table)
    ang = np.asarray(table[["phi", "theta", "psi"]], float)
    wn = np.asarray(table[list(WIND_NED)], float)
    wb = np.empty_like(wn)
    for k in range(len(wn)):
        wb[k] = rotation_nb(*ang[k]).T @ wn[k]  # eq. 2: NED to body is R_nb^T
    if relative:
        missing = [c for c in ("u", "v", "w") if c not in table]
        if missing:
            raise IdentificationError(f"relative wind needs the body velocities; flight lacks {', '.join(missing)}")
        wb = wb - np.asarray(table[["u", "v", "w"]], float)
    out = table.copy()
    for j, c in enumerate(WIND_BODY):
        out[c] = wb[:, j]
    return out


def physical_e(params: Any = None, structure: str = "paper9", height_m: float | None = None) -> Any:
    """The physical model's E' = df/dV_wind (body axes) from ``heliid.model.linearize``, reduced to
    ``structure``: the fallback when no wind was measured. Returns the reduced LinearModel (``.E``)."""
    from heliid.model import HelicopterParams, trim
    from heliid.model.linearize import linearize

    params = HelicopterParams.paper() if params is None else params
    return linearize(params, trim(params, height=height_m)).reduce(structure)


def relative_frobenius(E_est: np.ndarray, E_true: np.ndarray) -> float:
    """||E_est - E_true||_F / ||E_true||_F."""
    return float(np.linalg.norm(np.asarray(E_est) - E_true) / np.linalg.norm(E_true))


def default_free(states: Sequence[str], E_physical: np.ndarray | None = None, rel_tol: float = 1e-3
                 ) -> list[tuple[int, int]]:
    """Free entries of E': the physical model's non-zero pattern, else all non-kinematic rows."""
    if E_physical is not None:
        E_physical = np.asarray(E_physical, float)
        cut = rel_tol * np.max(np.abs(E_physical))
        return [(int(i), int(j)) for i, j in zip(*np.nonzero(np.abs(E_physical) > cut))]
    return [(i, j) for i, s in enumerate(states) if s not in KINEMATIC_STATES for j in range(3)]


@dataclass
class GustFit:
    """One estimate of E' with its uncertainty (cr: one-sigma bound per entry, 0 where held)."""

    method: str
    E: np.ndarray
    cr: np.ndarray
    cov: np.ndarray                      # over ``free`` entries, in that order
    free: list[tuple[int, int]]
    states: list[str]
    details: dict[str, Any] = field(default_factory=dict)

    def table(self) -> list[dict[str, Any]]:
        return [{"state": self.states[i], "wind": WIND_BODY[j], "value": float(self.E[i, j]),
                 "cr": float(self.cr[i, j])} for i, j in self.free]


def _concat(tables: Sequence[pd.DataFrame], columns: Sequence[str]) -> tuple[np.ndarray, np.ndarray, list]:
    """Stack several uniform tables into one array with segment boundaries (windows never cross them)."""
    arrays, segs, k, dts = [], [], 0, []
    for i, df in enumerate(tables):
        missing = [c for c in columns if c not in df]
        if missing:
            raise IdentificationError(f"gust flight {i} lacks channel(s) {', '.join(missing)}")
        t = np.asarray(df["time"], float)
        dts.append(float(np.median(np.diff(t))))
        x = np.column_stack([np.asarray(df[c], float) for c in columns])
        arrays.append(x)
        segs.append((k, k + len(x)))
        k += len(x)
    if max(dts) > 1.01 * min(dts):
        raise IdentificationError("gust flights have different sample times: use their uniform tables")
    return np.vstack(arrays), np.arange(k) * dts[0], segs


def fit_e_time(A, B, C, D, tables: Sequence[pd.DataFrame], inputs: Sequence[str], outputs: Sequence[str],
               states: Sequence[str], free: Sequence[tuple[int, int]], u_trim: Sequence[float] | None = None,
               window_s: float | None = 10.0, input_delay_s: Sequence[float] | None = None) -> GustFit:
    """Time-domain estimate of E' with A, B, C, D held (tables must carry u_wind, v_wind, w_wind)."""
    A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, D))
    n, m = B.shape
    data, t, segs = _concat(tables, list(inputs) + WIND_BODY + list(outputs))
    u = data[:, :m] - (np.zeros(m) if u_trim is None else np.asarray(u_trim, float))
    w = data[:, m:m + 3]
    y = data[:, m + 3:]
    free = [(int(i), int(j)) for i, j in free]

    def mats(theta):  # eq. 18: x' = A x + B u + E' V_wind, the wind as three more inputs
        E = np.zeros((n, 3))
        for (i, j), v in zip(free, theta):
            E[i, j] = v
        return A, np.hstack([B, E]), C, np.hstack([D, np.zeros((C.shape[0], 3))])

    names = [f"E[{states[i]},{WIND_BODY[j]}]" for i, j in free]
    delays = None if input_delay_s is None else list(input_delay_s) + [0.0, 0.0, 0.0]
    st = as_structure(mats, names=names, theta0=np.zeros(len(free)))
    res = OutputError(st, window_s=window_s, input_delay_s=delays, max_iter=6, hold="linear").fit(
        t, np.hstack([u, w]), y, segments=segs)
    E = mats(res.theta)[1][:, m:]
    cr = np.zeros((n, 3))
    for k, (i, j) in enumerate(free):
        cr[i, j] = res.cr[k]
    return GustFit("time", E, cr, res.cov, free, list(states),
                   {"iterations": res.iterations, "noise_rms": np.sqrt(res.R).tolist(), "window_s": window_s,
                    "samples": int(len(t))})


def fit_e_frequency(A, B, C, D, tables: Sequence[pd.DataFrame], inputs: Sequence[str], outputs: Sequence[str],
                    states: Sequence[str], free: Sequence[tuple[int, int]], w_min_rad_s: float | None = None,
                    w_max_rad_s: float = 12.0, coherence_min: float = 0.6, n_freq: int = 80,
                    E_hold: np.ndarray | None = None, eps_floor: float = 0.0,
                    cr_max_percent: float = 50.0) -> GustFit:
    """Frequency-domain estimate of E' with A held: fit of the conditioned wind-to-output FRFs.

    A wind component with no coherent point (e.g. vertical wind in a horizontal fan test) is not
    identified: its entries are held at ``E_hold`` (the physical E', or 0) with NaN bounds.
    """
    from heliid.ident.frf import compute_frfs

    A, C = np.atleast_2d(np.asarray(A, float)), np.atleast_2d(np.asarray(C, float))
    n = A.shape[0]
    # attitude angles are integrals of the rates: their windowed FRFs carry leakage bias at low frequency
    # with high coherence, and add no information the rates lack. Fit the rates when there are any.
    keep = [k for k, o in enumerate(outputs) if o not in ATTITUDE_OUTPUTS]
    if keep and len(keep) < len(outputs):
        outputs = [outputs[k] for k in keep]
        C = C[keep]
    frf = compute_frfs(list(tables), list(inputs) + WIND_BODY, list(outputs), w_min_rad_s=w_min_rad_s,
                       w_max_rad_s=w_max_rad_s, n_freq=n_freq)
    w = frf.freq_rad_s
    m = len(inputs)
    # G(jw) = C (jw I - A)^-1: [f, out, state]; the wind response is G E' (eq. 18)
    Gs = np.linalg.solve(1j * w[:, None, None] * np.eye(n)[None] - A[None],
                         np.broadcast_to(np.eye(n), (len(w), n, n)).astype(complex))
    G = C[None] @ Gs
    free = [(int(i), int(j)) for i, j in free]
    spacing = np.gradient(w)
    alpha = np.clip(spacing / (4 * np.pi / max(frf.meta.get("windows_s", [2 * np.pi / w[0]]))), 1e-3, 1.0)
    E = np.zeros((n, 3))
    cr = np.zeros((n, 3))
    cov = np.zeros((len(free), len(free)))
    used = {}
    held: list[str] = []
    dropped: list[str] = []
    chi2_tot, dof_tot = 0.0, 0
    for j in range(3):
        cols = [k for k, (i, jj) in enumerate(free) if jj == j]
        if not cols:
            continue
        rows_X, rows_z, rows_s = [], [], []
        for o in range(len(outputs)):
            T = frf.response[:, o, m + j]
            coh = frf.coherence[:, o, m + j]
            eps = frf.random_error[:, o, m + j]
            ok = (coh >= coherence_min) & np.isfinite(T)
            if not np.any(ok):
                continue
            # neighbouring grid points closer than the longest window's Hann resolution (4 pi / T) are not
            # independent: inflate their variance by resolution / spacing (equivalent independent points)
            # a relative-error floor: no single point is trusted beyond eps_floor (model fidelity, FRF bias),
            # so a few points with tiny random error cannot dominate the fit
            sig = np.maximum(np.maximum(eps[ok], eps_floor) * np.abs(T[ok]), 1e-12) / np.sqrt(alpha[ok])
            X = G[ok][:, o, :][:, [free[k][0] for k in cols]]
            rows_X.append(X)
            rows_z.append(T[ok])
            rows_s.append(sig)
            used[f"{outputs[o]}/{WIND_BODY[j]}"] = int(ok.sum())
        if not rows_X:
            # this wind component never drove an output coherently: not identified, held (and said so)
            for k in cols:
                i = free[k][0]
                E[i, j] = 0.0 if E_hold is None else float(np.asarray(E_hold)[i, j])
                cr[i, j] = np.nan
                cov[k, k] = np.nan
            held.append(WIND_BODY[j])
            continue
        X = np.vstack(rows_X)
        z = np.concatenate(rows_z)
        sd = np.concatenate(rows_s) / np.sqrt(2.0)  # per real and imaginary part
        Xr_all = np.vstack([X.real, X.imag]) / np.r_[sd, sd][:, None]
        zr0 = np.r_[z.real, z.imag] / np.r_[sd, sd]
        active = list(range(len(cols)))
        fixed_val = np.array([0.0 if E_hold is None else float(np.asarray(E_hold)[free[k][0], j]) for k in cols])
        while True:
            # CIFER practice: an entry whose bound exceeds cr_max_percent is held (physical value or 0), refit
            held_idx = [a for a in range(len(cols)) if a not in active]
            zr = zr0 - (Xr_all[:, held_idx] @ fixed_val[held_idx] if held_idx else 0.0)
            Xr = Xr_all[:, active]
            theta, *_ = np.linalg.lstsq(Xr, zr, rcond=None)
            v = zr - Xr @ theta
            dof = max(len(zr) - len(theta), 1)
            chi2 = float(v @ v) / dof
            cj = np.linalg.pinv(Xr.T @ Xr) * max(chi2, 1.0)
            crp = 100 * np.sqrt(np.maximum(np.diag(cj), 0)) / np.maximum(np.abs(theta), 1e-300)
            if len(active) == 0 or crp.max() <= cr_max_percent:
                break
            worst = active[int(np.argmax(crp))]
            active.remove(worst)
            dropped.append(f"E[{states[free[cols[worst]][0]]},{WIND_BODY[j]}]")
            if not active:
                theta, cj, v = np.zeros(0), np.zeros((0, 0)), zr
                break
        full = fixed_val.copy()
        full[active] = theta
        cfull = np.full((len(cols), len(cols)), 0.0)
        cfull[np.ix_(active, active)] = cj
        for a in range(len(cols)):
            if a not in active:
                cfull[a, a] = np.nan
        theta, cj = full, cfull
        chi2_tot += float(v @ v)
        dof_tot += dof
        for a, k in enumerate(cols):
            i = free[k][0]
            E[i, j] = theta[a]
            cr[i, j] = np.sqrt(max(cj[a, a], 0.0))
            for b, k2 in enumerate(cols):
                cov[k, k2] = cj[a, b]
    return GustFit("frequency", E, cr, cov, free, list(states),
                   {"points_used": used, "reduced_chi2": chi2_tot / max(dof_tot, 1), "not_identified": held,
                    "held_cr_above_limit": dropped,
                    "w_range_rad_s": [float(w[0]), float(w[-1])], "coherence_min": coherence_min})


@dataclass
class GustResult:
    """Both estimates, their predictions of a held-out gust flight, and the one written to MODEL.json."""

    fits: dict[str, GustFit]
    holdout: dict[str, VerificationResult]
    chosen: str
    notes: list[str] = field(default_factory=list)

    @property
    def E(self) -> np.ndarray:
        return self.fits[self.chosen].E

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"chosen": self.chosen, "notes": self.notes}
        for k, f in self.fits.items():
            out[k] = {"E": f.E.tolist(), "cr": f.cr.tolist(), "free": [list(e) for e in f.free],
                      "details": f.details}
            if k in self.holdout:
                out[k]["holdout_tic"] = self.holdout[k].tic
                out[k]["holdout_tic_mean"] = self.holdout[k].tic_mean
        if "none" in self.holdout:
            out["holdout_tic_without_E"] = self.holdout["none"].tic
        return out

    def apply(self, model: Any) -> Any:
        """Copy of the IdentifiedModel with E, E_source="gust-identified" and the estimates in extra["gust"]."""
        from dataclasses import replace

        extra = dict(model.extra)
        extra["gust"] = self.summary()
        return replace(model, E=self.E.copy(), E_source="gust-identified", disturbances=list(WIND_BODY),
                       extra=extra)


def _with_wind_model(model: Any, E: np.ndarray) -> Any:
    from heliid.ident.model_file import IdentifiedModel

    return IdentifiedModel(A=model.A, B=np.hstack([model.B, E]), C=model.C,
                           D=np.hstack([model.D, np.zeros((model.C.shape[0], 3))]), states=list(model.states),
                           inputs=list(model.inputs) + WIND_BODY, outputs=list(model.outputs),
                           input_delay_s=dict(model.input_delay_s), trim=model.trim)


def _fit_one(meth, model, C, D, tables, outs, free, window_s, delays, w_max_rad_s, E_physical) -> GustFit:
    if meth == "time":
        return fit_e_time(model.A, model.B, C, D, tables, model.inputs, outs, model.states, free,
                          window_s=window_s, input_delay_s=delays)
    return fit_e_frequency(model.A, model.B, C, D, tables, model.inputs, outs, model.states, free,
                           w_max_rad_s=w_max_rad_s, E_hold=E_physical)


def identify_gust(model: Any, flights: Sequence[Any], holdout: Any | None = None,
                  methods: Sequence[str] = ("frequency", "time"), free: Sequence[tuple[int, int]] | None = None,
                  E_physical: np.ndarray | None = None, outputs: Sequence[str] | None = None,
                  window_s: float | None = 10.0, w_max_rad_s: float = 12.0,
                  relative_wind: bool | str = "auto", rate_hz: float | None = 50.0) -> GustResult:
    """Estimate E' for ``model`` (IdentifiedModel: A, B held) from gust flights; predict ``holdout``.

    flights, holdout : Flight objects or uniform DataFrames with the NED wind logged.
    free : (state index, wind index) entries to estimate (default :func:`default_free`).
    relative_wind : use the air-relative velocity change ``V_wind - V_body`` as the disturbance input.
        In the full model velocity enters the rotor and tail forces only through ``V_body - V_wind``, so
        for the rows of a model without u, v, w (paper9) ``df/dV_body = -E'``: the gust pushes the
        helicopter, and its own velocity change acts through the same E'. "auto": when the model has no
        u, v, w states and the flight measures them.
    The estimate written by :meth:`GustResult.apply` is the method with the lower held-out TIC (time if
    no holdout is given: its bounds are exact least-squares bounds).
    """
    if not flights:
        raise IdentificationError("no gust flight given")
    tables = []
    notes: list[str] = []
    raw = [flight_table(f, rate_hz=rate_hz) for f in flights]
    if relative_wind == "auto":
        relative_wind = (not {"u", "v", "w"} <= set(model.states)) and all(
            all(c in df for c in ("u", "v", "w")) for df in raw)
    for k, df in enumerate(raw):
        require_wind(df, f"gust flight {k}")
        tables.append(body_wind(df, relative=bool(relative_wind)))
    if relative_wind:
        notes.append("disturbance input: air-relative velocity change (body wind minus measured body velocity)")
    outs = [o for o in (outputs or model.outputs) if all(o in df for df in tables)]
    if not outs:
        raise IdentificationError("the gust flights measure none of the model's outputs")
    rows = [model.outputs.index(o) for o in outs]
    C, D = model.C[rows], model.D[rows]
    free = list(free) if free is not None else default_free(model.states, E_physical)
    u_trim = [float((model.trim or {}).get("u", {}).get(i, 0.0)) for i in model.inputs]
    delays = [float(model.input_delay_s.get(i, 0.0)) for i in model.inputs]
    tables = [t.assign(**{i: t[i] - u0 for i, u0 in zip(model.inputs, u_trim)}) for t in tables]
    fits: dict[str, GustFit] = {}
    failed: dict[str, str] = {}
    for meth in methods:
        if meth not in ("time", "frequency"):
            raise IdentificationError(f"unknown gust method {meth!r} (frequency, time)")
        try:
            fits[meth] = _fit_one(meth, model, C, D, tables, outs, free, window_s, delays, w_max_rad_s,
                                  E_physical)
        except IdentificationError as exc:
            failed[meth] = str(exc)
            notes.append(f"{meth} method not available on these flights: {exc}")
    if not fits:
        raise IdentificationError("; ".join(f"{k} method: {v}" for k, v in failed.items()))
    hold: dict[str, VerificationResult] = {}
    if holdout is not None:
        hdf = flight_table(holdout, rate_hz=rate_hz)
        require_wind(hdf, "held-out gust flight")
        hdf = body_wind(hdf, relative=bool(relative_wind))
        for meth, fit in fits.items():
            hold[meth] = verify(_with_wind_model(model, fit.E), hdf, outputs=outs, window_s=window_s, hold="linear",
                                rate_hz=None)
        hold["none"] = verify(_with_wind_model(model, np.zeros((len(model.states), 3))), hdf, outputs=outs,
                              window_s=window_s, hold="linear", rate_hz=None)
        chosen = min(fits, key=lambda k: hold[k].tic_mean)
    else:
        chosen = "time" if "time" in fits else next(iter(fits))
        notes.append("no held-out gust flight given: the prediction TIC was not measured")
    return GustResult(fits, hold, chosen, notes)
