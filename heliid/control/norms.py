"""System norms computed without python-control: the H-infinity norm (Hamiltonian bisection) and the H2 norm.

The H-infinity norm uses the two-step algorithm of Bruinsma and Steinbuch (1990, "A fast algorithm to
compute the H-infinity norm of a transfer function matrix"):

1. a lower bound ``gamma_lb`` from sigma_max(G(jw)) at w = 0, w = infinity (sigma_max(D)) and at the
   natural frequency of the most lightly damped pole, so a very sharp resonance is found at once;
2. with ``gamma = (1 + 2 tol) gamma_lb``, the imaginary-axis eigenvalues j w_1 < ... < j w_k of the
   Hamiltonian M(gamma) are exactly the frequencies where some singular value of G(jw) equals gamma;
   sigma_max at the geometric midpoints of consecutive crossings gives a new lower bound. When M(gamma)
   has no imaginary-axis eigenvalue, gamma is an upper bound and the loop stops (quadratic convergence).

It is correct for non-square systems (the Hamiltonian uses R = gamma^2 I - D'D of the input size and
I + D R^-1 D' of the output size).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

__all__ = ["hinf_norm", "h2_norm", "sigma_max"]


def _as_matrices(sys_or_A, B=None, C=None, D=None):
    if B is None:
        sys = sys_or_A
        A, B, C, D = sys.A, sys.B, sys.C, sys.D
    else:
        A = sys_or_A
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, -1)
    C = np.asarray(C, dtype=float).reshape(-1, n)
    if D is None:
        D = np.zeros((C.shape[0], B.shape[1]))
    D = np.asarray(D, dtype=float).reshape(C.shape[0], B.shape[1])
    return A, B, C, D


def sigma_max(A, B, C, D, omega_rad_s: float) -> float:
    """Largest singular value of G(j omega) = C (j omega I - A)^-1 B + D."""
    n = A.shape[0]
    if not np.isfinite(omega_rad_s):
        return float(np.linalg.norm(D, 2)) if D.size else 0.0
    G = D + C @ np.linalg.solve(1j * omega_rad_s * np.eye(n) - A, B) if n else D.astype(complex)
    return float(np.linalg.norm(G, 2)) if G.size else 0.0


def _hamiltonian(A, B, C, D, gamma):
    """M(gamma): j w is an eigenvalue iff gamma is a singular value of G(j w) (gamma > sigma_max(D))."""
    m = B.shape[1]
    p = C.shape[0]
    R = gamma**2 * np.eye(m) - D.T @ D
    Ri = np.linalg.inv(R)
    Ab = A + B @ Ri @ D.T @ C
    return np.block([[Ab, B @ Ri @ B.T], [-C.T @ (np.eye(p) + D @ Ri @ D.T) @ C, -Ab.T]])


def hinf_norm(sys_or_A, B=None, C=None, D=None, rtol: float = 1e-10, max_iter: int = 100,
              return_frequency: bool = False):
    """H-infinity norm of a continuous-time system, by Hamiltonian bisection (Bruinsma-Steinbuch).

    Call as ``hinf_norm(A, B, C, D)`` or ``hinf_norm(sys)`` with anything that has A, B, C, D attributes.
    Returns ``inf`` if A has an eigenvalue with non-negative real part (the H-infinity norm of an
    unstable system is unbounded). With ``return_frequency`` returns (norm, peak frequency in rad/s;
    ``inf`` when the peak is at infinite frequency).
    """
    A, B, C, D = _as_matrices(sys_or_A, B, C, D)
    n = A.shape[0]
    if B.shape[1] == 0 or C.shape[0] == 0:
        return (0.0, 0.0) if return_frequency else 0.0
    poles = np.linalg.eigvals(A) if n else np.zeros(0)
    if n and np.max(poles.real) >= -1e-13 * max(1.0, np.max(np.abs(poles))):
        return (np.inf, np.nan) if return_frequency else np.inf
    if n == 0:
        val = float(np.linalg.norm(D, 2))
        return (val, 0.0) if return_frequency else val

    # step 1: lower bound from w = 0, w = inf and the most lightly damped pole
    candidates = [0.0, np.inf]
    if np.any(np.abs(poles.imag) > 0):
        cplx = poles[np.abs(poles.imag) > 0]
        ratio = np.abs(cplx.imag / cplx.real) / np.abs(cplx)
        candidates.append(float(np.abs(cplx[np.argmax(ratio)])))
    else:
        candidates.append(float(np.min(np.abs(poles))))
    values = [sigma_max(A, B, C, D, w) for w in candidates]
    k = int(np.argmax(values))
    gamma_lb, w_peak = values[k], candidates[k]
    if gamma_lb == 0.0:
        return (0.0, 0.0) if return_frequency else 0.0

    # step 2: imaginary-axis eigenvalues of M(gamma) bracket the frequencies above gamma
    for _ in range(max_iter):
        gamma = (1.0 + 2.0 * rtol) * gamma_lb
        ev = np.linalg.eigvals(_hamiltonian(A, B, C, D, gamma))
        scale = max(1.0, float(np.max(np.abs(ev))))
        on_axis = ev[(np.abs(ev.real) <= 1e-8 * scale) & (ev.imag >= 0)]
        w = np.sort(on_axis.imag)
        # a tiny real part may hide a true crossing pair; confirm by evaluation
        w = w[[sigma_max(A, B, C, D, wi) >= gamma * (1 - 1e-6) for wi in w]] if w.size else w
        if w.size < 2:
            # no crossing: gamma is an upper bound. A single crossing (a tangency at w = 0 or a
            # numerically merged pair) means the peak is already found to within tolerance.
            if w.size == 1:
                val = sigma_max(A, B, C, D, w[0])
                if val > gamma_lb:
                    gamma_lb, w_peak = val, float(w[0])
            break
        mids = np.sqrt(np.maximum(w[:-1], 0.0) * w[1:])
        mids = np.where(w[:-1] <= 0.0, 0.5 * w[1:], mids)
        vals = [sigma_max(A, B, C, D, wi) for wi in mids]
        j = int(np.argmax(vals))
        if vals[j] <= gamma_lb * (1 + rtol):
            break
        gamma_lb, w_peak = vals[j], float(mids[j])
    return (gamma_lb, w_peak) if return_frequency else gamma_lb


def h2_norm(sys_or_A, B=None, C=None, D=None) -> float:
    """H2 norm sqrt(trace(C Wc C')) with Wc the controllability Gramian; inf if unstable or D != 0."""
    A, B, C, D = _as_matrices(sys_or_A, B, C, D)
    if A.shape[0] == 0:
        return 0.0 if not np.any(D) else np.inf
    if np.max(np.linalg.eigvals(A).real) >= 0 or np.any(D != 0):
        return np.inf
    Wc = sla.solve_continuous_lyapunov(A, -B @ B.T)
    return float(np.sqrt(max(np.trace(C @ Wc @ C.T), 0.0)))
