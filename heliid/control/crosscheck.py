"""An independent reference for gamma_opt: SLICOT's output-feedback H-infinity routine (SB10AD, via slycot).

SB10AD (what python-control's ``hinfsyn`` wraps) needs D21 full row rank, so it cannot take the state
y = x directly. We give it y = x + eps v (v an extra disturbance), find its optimal level by bisection on
SB10AD's own feasibility test (job=4; a level counts only if the closed loop is stable and its norm, by
SLICOT's AB13DD, is below it; isolated spurious failures are probed around), and extrapolate eps -> 0 with a
quadratic through three values of eps (the level converges linearly in eps to the state-feedback
gamma_opt). None of this shares code with :mod:`heliid.control.hinf`. Measured accuracy floor of this
reference: about 1e-5 to 5e-5 relative on some random plants (SB10AD's internal tolerances; at eps below
1e-4 it fails outright on some), so it is a coarse check.

:func:`scipy_are_gamma` is the second reference: scipy's ``solve_continuous_are`` (generalized Schur of the
extended pencil, a different algorithm from our Hamiltonian Schur route) with the indefinite weight
blkdiag(D'D, -gamma^2 I) as PRACTICE.md describes, each level accepted only if P is symmetric positive
semidefinite, A + B F is Hurwitz, the residual of eq. 24 is small and the closed loop's norm (SLICOT's
AB13DD) is below it; bisection to 1e-10.
"""

from __future__ import annotations

import numpy as np

__all__ = ["regularized_plant", "slicot_gamma", "slicot_gamma_extrapolated", "scipy_are_gamma"]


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
    Ac, Bc, Cc, Dc = out[5], out[6], out[7], out[8]
    if not np.max(np.linalg.eigvals(Ac).real) < 0:
        return False
    # SB10AD can also return a stabilizing controller that does not reach gamma: certify the level with
    # SLICOT's own norm (AB13DD), so every level counted as feasible is a proven upper bound
    import control

    return bool(control.norm(control.ss(Ac, Bc, Cc, Dc), "inf", tol=1e-10) < gamma)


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
            continue
        # SB10AD fails spuriously at isolated levels (seen on unstable random plants): a feasible level
        # just above mid is a valid new upper end; only if all probes fail is mid taken as infeasible
        for f in (1 + 1e-9, 1 + 1e-7, 1 + 1e-5, 1 + 1e-3):
            if mid * f < hi and _feasible(A, Bp, Cp, Dp, m, mid * f):
                hi = mid * f
                break
        else:
            lo = mid
    return hi


def slicot_gamma_extrapolated(A, B, E, C, D, eps=(4e-4, 2e-4, 1e-4), rtol: float = 1e-9):
    """(gamma extrapolated to eps = 0, list of per-eps levels). Starting level from an LQR loop's norm."""
    import control

    A, B, E, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, E, C, D))
    K = control.lqr(A, B, C.T @ C, D.T @ D, C.T @ D)[0]
    start = 1.05 * float(control.norm(control.ss(A - B @ K, E, C - D @ K, 0), "inf"))
    values = [slicot_gamma(A, B, E, C, D, e, start, rtol=rtol) for e in eps]
    coef = np.polyfit(np.asarray(eps), np.asarray(values), len(eps) - 1)
    return float(coef[-1]), values


def _scipy_feasible(A, B, E, C, D, gamma: float) -> bool:
    import scipy.linalg as sla

    n, m = B.shape
    nw = E.shape[1]
    R = sla.block_diag(D.T @ D, -gamma**2 * np.eye(nw))
    S = np.hstack([C.T @ D, np.zeros((n, nw))])
    try:
        P = sla.solve_continuous_are(A, np.hstack([B, E]), C.T @ C, R, s=S)
    except (np.linalg.LinAlgError, ValueError):
        return False
    if not np.all(np.isfinite(P)):
        return False
    scale = max(1.0, float(np.linalg.norm(P, 2)))
    if np.linalg.norm(P - P.T, 2) > 1e-6 * scale:
        return False
    P = 0.5 * (P + P.T)
    if np.linalg.eigvalsh(P).min() < -1e-9 * scale:
        return False
    Ri = np.linalg.inv(D.T @ D)
    F = -Ri @ (D.T @ C + B.T @ P)
    if np.max(np.linalg.eigvals(A + B @ F).real) >= 0:
        return False
    res = P @ A + A.T @ P + C.T @ C + P @ E @ E.T @ P / gamma**2 - (P @ B + C.T @ D) @ Ri @ (D.T @ C + B.T @ P)
    if np.linalg.norm(res, 2) > 1e-6 * max(1.0, scale**2):
        return False
    # below gamma_opt scipy can return a P passing all the above (seen on random plants): certify the level
    # with the closed loop's norm by SLICOT's AB13DD
    import control

    cl = control.ss(A + B @ F, E, C + D @ F, np.zeros((C.shape[0], nw)))
    return bool(control.norm(cl, "inf", tol=1e-12) < gamma)


def scipy_are_gamma(A, B, E, C, D, gamma_start: float | None = None, rtol: float = 1e-10) -> float:
    """gamma_opt by bisection on scipy's ARE solver with the acceptance tests above."""
    import control

    A, B, E, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, E, C, D))
    if gamma_start is None:
        K = control.lqr(A, B, C.T @ C, D.T @ D, C.T @ D)[0]
        gamma_start = 1.05 * float(control.norm(control.ss(A - B @ K, E, C - D @ K, 0), "inf"))
    hi = float(gamma_start)
    for _ in range(60):
        if _scipy_feasible(A, B, E, C, D, hi):
            break
        hi *= 2.0
    lo = hi * 1e-6
    while (hi - lo) > rtol * hi:
        mid = np.sqrt(lo * hi) if hi / lo > 10 else 0.5 * (lo + hi)
        if _scipy_feasible(A, B, E, C, D, mid):
            hi = mid
        else:
            lo = mid
    return hi
