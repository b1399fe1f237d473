"""An independent reference for gamma_opt: SLICOT's output-feedback H-infinity routine (SB10AD, via slycot).

SB10AD (what python-control's ``hinfsyn`` wraps) needs D21 full row rank, so it cannot take the state
y = x directly. We give it y = x + eps v (v an extra disturbance), find its optimal level by bisection on
SB10AD's own feasibility test (job=4, closed loop checked stable), and extrapolate eps -> 0 with a
quadratic through three values of eps (the level converges linearly in eps to the state-feedback
gamma_opt). None of this shares code with :mod:`heliid.control.hinf`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["regularized_plant", "slicot_gamma", "slicot_gamma_extrapolated"]


def regularized_plant(A, B, E, C, D, eps: float):
    """(Bp, Cp, Dp) of the plant with inputs [w, v, u] and outputs [z, y = x + eps v]."""
    n, m = B.shape
    nw, p = E.shape[1], C.shape[0]
    Bp = np.hstack([E, np.zeros((n, n)), B])
    Cp = np.vstack([C, np.eye(n)])
    Dp = np.block([[np.zeros((p, nw)), np.zeros((p, n)), D],
                   [np.zeros((n, nw)), eps * np.eye(n), np.zeros((n, m))]])
    return Bp, Cp, Dp


def _feasible(A, Bp, Cp, Dp, ncon: int, gamma: float) -> bool:
    import slycot

    n = A.shape[0]
    try:
        out = slycot.sb10ad(n, Bp.shape[1], Cp.shape[0], ncon, n, gamma, A, Bp, Cp, Dp, job=4)
    except Exception:  # SLICOT reports infeasibility as an exception
        return False
    return bool(np.max(np.linalg.eigvals(out[5]).real) < 0)


def slicot_gamma(A, B, E, C, D, eps: float, gamma_start: float, rtol: float = 1e-10) -> float:
    """Optimal level of the eps-regularized output-feedback problem, by bisection on SB10AD."""
    Bp, Cp, Dp = regularized_plant(A, B, E, C, D, eps)
    m = B.shape[1]
    hi = float(gamma_start)
    for _ in range(60):
        if _feasible(A, Bp, Cp, Dp, m, hi):
            break
        hi *= 2.0
    lo = hi * 1e-3
    while (hi - lo) > rtol * hi:
        mid = np.sqrt(lo * hi) if hi / lo > 10 else 0.5 * (lo + hi)
        if _feasible(A, Bp, Cp, Dp, m, mid):
            hi = mid
        else:
            lo = mid
    return hi


def slicot_gamma_extrapolated(A, B, E, C, D, eps=(4e-4, 2e-4, 1e-4)):
    """(gamma extrapolated to eps = 0, list of per-eps levels). Starting level from an LQR loop's norm."""
    import control

    A, B, E, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, E, C, D))
    K = control.lqr(A, B, C.T @ C, D.T @ D, C.T @ D)[0]
    start = 1.05 * float(control.norm(control.ss(A - B @ K, E, C - D @ K, 0), "inf"))
    values = [slicot_gamma(A, B, E, C, D, e, start) for e in eps]
    coef = np.polyfit(np.asarray(eps), np.asarray(values), len(eps) - 1)
    return float(coef[-1]), values
