"""Robustness from identification: the controller on models drawn from the identified parameter covariance.

``IdentifiedModel.sample`` draws the models (Gaussian, Cramer-Rao covariance); everything after that is
batched numpy on stacked matrices (one ``eigvals`` for all closed loops, one modal frequency response per
chunk of samples), so 1000 samples take seconds. Per sample: stability, slowest pole, worst damping,
loop-at-a-time gain and phase margins at every actuator and sensor, per-loop disk margins, and the
H-infinity norm from wind to attitudes and rates (grid peak refined locally around each sample's peak;
the nominal analysis uses the exact Hamiltonian norm).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import pandas as pd

from heliid.errors import ArtifactError
from heliid.validate import freq
from heliid.validate.guidelines import Check, check
from heliid.validate.linear import (
    ATTITUDE_STATES,
    RATE_STATES,
    as_linear_controller,
    closed_loop,
    loop_responses,
    match_signals,
)

__all__ = ["robustness", "RobustnessResult", "stack_models", "summarize_samples", "input_uncertainty"]


@dataclass
class RobustnessResult:
    """Per-sample table (``samples``), summary statistics, the worst case and the checks."""

    controller: str
    n: int
    seed: int | None
    share_stable: float
    samples: pd.DataFrame = field(repr=False)
    summary: dict[str, dict[str, float]]
    worst: dict[str, Any]
    checks: list[Check]

    def to_dict(self) -> dict[str, Any]:
        return {"controller": self.controller, "n": self.n, "seed": self.seed, "share_stable": self.share_stable,
                "summary": self.summary, "worst": self.worst, "checks": [c.to_dict() for c in self.checks]}


def stack_models(models) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Stacked A (k, n, n), B (k, n, m), E (k, n, d) or None."""
    A = np.stack([m.A for m in models])
    B = np.stack([m.B for m in models])
    E = None if models[0].E is None else np.stack([m.E for m in models])
    return A, B, E


def _hinf_batch(A_cl, E_cl, Cz, w, stable) -> tuple[np.ndarray, np.ndarray]:
    """Peak sigma_max of Cz (sI - A_cl)^-1 E_cl per sample: grid, then a local fine grid around the peak."""
    lam, V = np.linalg.eig(A_cl)
    CV = Cz @ V
    VinvE = np.linalg.solve(V, E_cl.astype(complex))
    H = freq.modal_response(lam, CV, VinvE, 1j * w)
    sv = freq.sigma_max(H)
    # add each sample's lightly damped pole frequencies, where sharp resonances sit
    wpk = np.clip(np.abs(lam), w[0], w[-1])
    svp = freq.sigma_max(freq.modal_response(lam, CV, VinvE, 1j * wpk))
    i = np.argmax(sv, -1)
    peak, w_peak = sv[np.arange(len(i)), i], w[i]
    j = np.argmax(svp, -1)
    use_p = svp[np.arange(len(j)), j] > peak
    w_peak = np.where(use_p, wpk[np.arange(len(j)), j], w_peak)
    peak = np.maximum(peak, svp[np.arange(len(j)), j])
    step = np.log(w[1] / w[0])
    for _ in range(2):  # two passes of a 41-point local grid, +-1 step around the current peak
        loc = w_peak[:, None] * np.exp(np.linspace(-step, step, 41))[None, :]
        sl = freq.sigma_max(freq.modal_response(lam, CV, VinvE, 1j * loc))
        k = np.argmax(sl, -1)
        better = sl[np.arange(len(k)), k] > peak
        peak = np.where(better, sl[np.arange(len(k)), k], peak)
        w_peak = np.where(better, loc[np.arange(len(k)), k], w_peak)
        step = step / 20
    return np.where(stable, peak, np.inf), np.where(stable, w_peak, np.nan)


def robustness(model, controller, n: int = 1000, seed: int | None = 0, models=None,
               w: np.ndarray | None = None, chunk: int = 100, overrides: dict[str, float] | None = None,
               progress: Callable[[float], None] | None = None, name: str | None = None) -> RobustnessResult:
    """Fly the controller's linear loops on n models drawn from the identification covariance.

    models : give the sampled models yourself (then n and seed are ignored). w : frequency grid for the
    margins (rad/s; 400 log points, 0.01-1000 rad/s by default). progress(fraction) after each chunk.
    """
    ctrl = as_linear_controller(controller)
    label = name or ctrl.name
    if models is None:
        models = model.sample(n, np.random.default_rng(seed))
    if not models:
        raise ArtifactError("no model samples to analyse")
    n = len(models)
    mp = match_signals(model, ctrl)
    A, B, E = stack_models(models)
    w = freq.frequency_grid(1e-2, 1e3, 400) if w is None else np.asarray(w, dtype=float)
    A_cl, _, E_cl, n_plant = closed_loop(A, B, E, ctrl, mp)
    poles = np.linalg.eigvals(A_cl)
    max_real = poles.real.max(-1)
    stable = max_real < 0
    wn = np.abs(poles)
    with np.errstate(divide="ignore", invalid="ignore"):
        zeta = np.where(wn > 0, -poles.real / wn, 1.0)
    osc = np.where(np.abs(poles.imag) > 1e-9, zeta, np.inf).min(-1)
    zeta = np.where(np.isfinite(osc), osc, zeta.min(-1))  # as the nominal analysis: oscillatory modes first
    cols: dict[str, np.ndarray] = {"stable": stable, "max_real_pole": max_real, "min_damping": zeta}
    act_names = list(ctrl.inputs)
    sen_names = None
    per: dict[str, list[np.ndarray]] = {}
    for c0 in range(0, n, chunk):
        sl = slice(c0, min(n, c0 + chunk))
        lr = loop_responses(A[sl], B[sl], ctrl, mp, w, full=False)
        sen_names = [ctrl.states[i] for i in lr["sensors"]]
        for where, Ls, names in (("act", lr["L_act"], act_names), ("sen", lr["L_sen"], sen_names)):
            for i, nm in enumerate(names):
                mg = freq.siso_margins(w, Ls[..., i])
                alpha = 1.0 / np.max(np.abs(1.0 / (1.0 + Ls[..., i]) - 0.5), -1)
                per.setdefault(f"gm_db_{where}_{nm}", []).append(mg["gm_db"])
                per.setdefault(f"pm_deg_{where}_{nm}", []).append(mg["pm_deg"])
                per.setdefault(f"disk_alpha_{where}_{nm}", []).append(alpha)
        if progress is not None:
            progress(sl.stop / n * 0.8)
    for k, v in per.items():
        cols[k] = np.where(stable, np.concatenate(v), np.nan)
    gm_cols = [k for k in cols if k.startswith("gm_db_")]
    pm_cols = [k for k in cols if k.startswith("pm_deg_")]
    al_cols = [k for k in cols if k.startswith("disk_alpha_")]
    cols["min_gm_db"] = np.where(stable, np.min([cols[k] for k in gm_cols], 0), -np.inf)
    cols["min_pm_deg"] = np.where(stable, np.min([cols[k] for k in pm_cols], 0), -np.inf)
    cols["min_disk_alpha"] = np.where(stable, np.min([cols[k] for k in al_cols], 0), 0.0)
    zs = [s for s in ATTITUDE_STATES + RATE_STATES if s in model.states]
    if E_cl is not None and zs:
        Cz = np.zeros((len(zs), A_cl.shape[-1]))
        for r, s in enumerate(zs):
            Cz[r, list(model.states).index(s)] = 1.0
        hv, hw = [], []
        for c0 in range(0, n, chunk):
            sl = slice(c0, min(n, c0 + chunk))
            a, b = _hinf_batch(A_cl[sl], E_cl[sl], Cz, w, stable[sl])
            hv.append(a)
            hw.append(b)
        cols["hinf_wind"] = np.concatenate(hv)
        cols["hinf_w_peak"] = np.concatenate(hw)
    if progress is not None:
        progress(1.0)
    return summarize_samples(pd.DataFrame(cols), label, seed, overrides)


def summarize_samples(df: pd.DataFrame, label: str, seed, overrides=None) -> RobustnessResult:
    """Share stable, percentiles over the stable samples, the worst case and the checks of a sample table.

    df needs ``stable``, ``max_real_pole``, ``min_gm_db``, ``min_pm_deg`` (and optionally ``min_damping``,
    ``min_disk_alpha``, ``hinf_wind``), one row per sample.
    """
    n = len(df)
    stable = df["stable"].to_numpy(dtype=bool)
    max_real = df["max_real_pole"].to_numpy(dtype=float)
    share = float(stable.mean())
    summary = {}
    for k in ("max_real_pole", "min_damping", "min_gm_db", "min_pm_deg", "min_disk_alpha", "hinf_wind"):
        if k not in df:
            continue
        v = df.loc[stable, k].to_numpy(dtype=float)
        v = v[np.isfinite(v)]
        summary[k] = ({"min": float(v.min()), "p5": float(np.percentile(v, 5)), "median": float(np.median(v)),
                       "p95": float(np.percentile(v, 95)), "max": float(v.max())} if v.size else {})
    worst: dict[str, Any] = {"n_unstable": int((~stable).sum())}
    if stable.any():
        st = df[stable]
        worst["min_gm_db"] = {"value": float(st["min_gm_db"].min()), "sample": int(st["min_gm_db"].idxmin())}
        worst["min_pm_deg"] = {"value": float(st["min_pm_deg"].min()), "sample": int(st["min_pm_deg"].idxmin())}
        if "hinf_wind" in st:
            worst["hinf_wind"] = {"value": float(st["hinf_wind"].max()), "sample": int(st["hinf_wind"].idxmax())}
    if (~stable).any():
        worst["most_unstable"] = {"value": float(max_real.max()), "sample": int(np.argmax(max_real))}
    checks = [
        check("closed_loop_stable", share, f"{label} share of {n} sampled models", overrides, limit=1.0),
        check("gain_margin_db", df["min_gm_db"].min(), f"{label} worst of {n} samples", overrides),
        check("phase_margin_deg", df["min_pm_deg"].min(), f"{label} worst of {n} samples", overrides),
    ]
    return RobustnessResult(label, n, seed, share, df, summary, worst, checks)


def input_uncertainty(model, controller, models, w: np.ndarray | None = None, chunk: int = 100) -> dict[str, Any]:
    """Multiplicative input uncertainty covering the sampled models, and the robust-stability test with it.

    Per frequency, each sample's plant is written P_k = P0 (I + D_k) in the least-squares sense,
    D_k = P0^+ (P_k - P0) (P0 is tall: states x inputs); l_I(w) = max_k sigma_max(D_k) and ``unexplained``
    = max_k ||P_k - P0 (I + D_k)|| / ||P_k - P0|| says how much of the spread the input form misses.
    Robust stability for every plant P0 (I + W D), ||D|| <= 1 with |W| >= l_I holds if
    sigma_max(T_I) l_I < 1 at every frequency (T_I = L (I + L)^-1 at the actuators, nominal loop):
    ``rs_peak`` = max_w sigma_max(T_I) l_I. A first-order weight W(s) = (tau s + r0) / (tau s / r_inf + 1)
    is fitted above l_I (the candidate on a parameter grid with the smallest max |W| sigma(T_I)). The test
    only counts (``robustly_stable`` not None) when the input form explains the spread (``covers``).
    """
    ctrl = as_linear_controller(controller)
    mp = match_signals(model, ctrl)
    w = freq.frequency_grid(1e-2, 1e3, 200) if w is None else np.asarray(w, dtype=float)
    nom = loop_responses(model.A, model.B, ctrl, mp, w, full=False)
    P0 = nom["P"]  # (n_w, n, m)
    T_I = -nom["M_u"] @ nom["S_u"]  # L (I + L)^-1 with L = -M_u
    sT = freq.sigma_max(T_I)
    pinv = np.linalg.pinv(P0)
    A, B, _ = stack_models(models)
    lI = np.zeros(w.size)
    unexplained = np.zeros(w.size)
    for c0 in range(0, len(models), chunk):
        sl = slice(c0, min(len(models), c0 + chunk))
        Pk = loop_responses(A[sl], B[sl], ctrl, mp, w, full=False)["P"]
        dP = Pk - P0
        D = pinv @ dP
        lI = np.maximum(lI, freq.sigma_max(D).max(0))
        res = np.linalg.norm(dP - P0 @ D, axis=(-2, -1)) / np.maximum(np.linalg.norm(dP, axis=(-2, -1)), 1e-300)
        unexplained = np.maximum(unexplained, res.max(0))
    rs = sT * lI
    # first-order weight covering l_I: grid over (r0, r_inf, tau)
    best = None
    s = 1j * w
    for r0 in np.geomspace(max(lI.min(), 1e-4), max(lI.max(), 1e-4), 12):
        for rinf in np.geomspace(max(lI.max(), 1e-4), 50 * max(lI.max(), 1e-4), 8):
            for tau in np.geomspace(1.0 / w[-1], 1.0 / w[0], 40):
                W = np.abs((tau * s + r0) / (tau * s / rinf + 1))
                if np.all(W >= lI) and (best is None or np.max(W * sT) < best[0]):
                    best = (float(np.max(W * sT)), float(r0), float(rinf), float(tau))
    weight = None if best is None else {"r0": best[1], "r_inf": best[2], "tau_s": best[3], "rs_peak": best[0]}
    i = int(np.argmax(rs))
    covers = bool(unexplained.max() <= COVER_TOLERANCE)
    return {"w": w, "l_I": lI, "sigma_T_I": sT, "l_I_max": float(lI.max()), "rs_peak": float(rs[i]),
            "w_rs_peak": float(w[i]),
            "covers": covers, "robustly_stable": bool(rs[i] < 1.0) if covers else None,
            "unexplained_max": float(unexplained.max()), "weight": weight, "n_models": len(models),
            "inputs": list(ctrl.inputs),
            "note": ("the input-multiplicative form describes the sampled plants" if covers else
                     f"the input-multiplicative form leaves up to {100 * unexplained.max():.0f} % of the sampled "
                     "plants' spread unexplained (parameters acting like state/output uncertainty): no "
                     "robust-stability conclusion from this weight")}


#: largest share of the sampled spread the input-multiplicative form may leave out for its RS test to count
COVER_TOLERANCE = 0.1
