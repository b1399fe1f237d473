"""Frequency-domain building blocks for closed-loop analysis, vectorised over model samples.

Everything here works on plain arrays: frequency responses shaped ``(..., n_w, p, m)`` (leading axes are
model samples), SISO responses shaped ``(..., n_w)``. No python-control objects in these functions, so a
robustness campaign over 1000 sampled models stays a handful of batched numpy calls.

Definitions (documented in ``docs/validation.md``):

- Loop-at-a-time margins: the loop is broken at one channel with all others closed; for the SISO loop
  gain L(jw) (negative-feedback convention) the phase margin is min |180 deg + angle L| over the
  crossovers |L| = 1 (the smallest phase lag or lead that destabilizes), the gain margins are the
  factors 1/|L| at the crossings of the negative real axis that bound the nominal gain 1 from above
  and below.
- Disk margin (balanced, skew 0; Seiler, Packard & Gahinet 2020, "An introduction to disk margins"):
  alpha_max = 1 / sup_w mu(S(jw) - I/2) = 2 / sup_w mu(S - T), with the structured singular value mu over
  diagonal complex perturbations (one per loop; for one loop mu is |.|). Disk gain margin
  (2 + alpha)/(2 - alpha), disk phase margin 2 atan(alpha/2).
- Attitude bandwidth and phase delay (ADS-33E-PRF): w_180 where the phase is -180 deg; phase-limited
  bandwidth where the phase is -135 deg; gain-limited bandwidth where the gain is 6 dB above the gain at
  w_180; phase delay tau_p = -(phase(2 w_180) + 180 deg) / (57.3 * 2 w_180), positive for a lag.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
from numba import njit

__all__ = [
    "frequency_grid",
    "ss_freqresp",
    "modal_response",
    "delay_factors",
    "loop_at_a_time",
    "sigma_max",
    "siso_margins",
    "disk_margin_from_alpha",
    "mu_upper_diag",
    "bandwidth_phase_delay",
    "sensitivity_metrics",
    "hinf_norm_ss",
]


def frequency_grid(w_min: float = 1e-2, w_max: float = 1e3, n: int = 1500) -> np.ndarray:
    """Log-spaced frequencies in rad/s."""
    return np.logspace(np.log10(w_min), np.log10(w_max), n)


def ss_freqresp(A, B, C, D, w) -> np.ndarray:
    """Frequency response C (jw I - A)^-1 B + D, shape (..., n_w, p, m).

    A (..., n, n), B (..., n, m), C (..., p, n), D (..., p, m); leading axes broadcast. Uses one
    eigendecomposition per sample (A = V diag(lam) V^-1); falls back to linear solves for samples whose
    eigenvector matrix is badly conditioned (near-defective A).
    """
    A, B, C, D = (np.asarray(x) for x in (A, B, C, D))
    w = np.asarray(w, dtype=float)
    s = 1j * w
    n = A.shape[-1]
    if n == 0:
        return np.broadcast_to(D[..., None, :, :], D.shape[:-2] + (w.size,) + D.shape[-2:]).astype(complex)
    lam, V = np.linalg.eig(A)
    cond = np.linalg.cond(V)
    Vinv_B = np.linalg.solve(V, np.broadcast_to(B, A.shape[:-2] + B.shape[-2:]).astype(complex))
    CV = C @ V
    # H[k, w] = CV diag(1/(s - lam)) Vinv_B + D
    inv = 1.0 / (s[..., :, None] - lam[..., None, :])  # (..., n_w, n)
    # batched matmul is much faster than a three-operand einsum here
    H = CV[..., None, :, :] @ (inv[..., :, None] * Vinv_B[..., None, :, :]) + D[..., None, :, :]
    bad = ~np.isfinite(cond) | (cond > 1e8)
    if np.any(bad):
        H = np.array(H)
        idx = np.argwhere(np.atleast_1d(bad))
        for k in idx:
            k = tuple(k) if A.ndim > 2 else ()
            Ak, Bk = A[k], np.broadcast_to(B, A.shape[:-2] + B.shape[-2:])[k]
            Ck = np.broadcast_to(C, A.shape[:-2] + C.shape[-2:])[k]
            Dk = np.broadcast_to(D, A.shape[:-2] + D.shape[-2:])[k]
            X = np.linalg.solve(s[:, None, None] * np.eye(n) - Ak, np.broadcast_to(Bk, (w.size,) + Bk.shape))
            H[k] = Ck @ X + Dk
    return H


def modal_response(lam, CV, VinvB, s) -> np.ndarray:
    """C (sI - A)^-1 B from a modal form: lam (..., n), CV = C V (..., p, n), VinvB = V^-1 B (..., n, m).

    s (..., n_w) complex, one grid per sample allowed. Returns (..., n_w, p, m).
    """
    inv = 1.0 / (s[..., :, None] - lam[..., None, :])
    return CV[..., None, :, :] @ (inv[..., :, None] * VinvB[..., None, :, :])


def delay_factors(w, delays_s) -> np.ndarray:
    """exp(-j w tau) per channel, shape (n_w, n_channels): an exact input delay in the frequency domain."""
    tau = np.asarray(delays_s, dtype=float)
    return np.exp(-1j * np.asarray(w)[:, None] * tau[None, :])


def loop_at_a_time(M: np.ndarray) -> np.ndarray:
    """SISO loop gains L_i (negative-feedback convention) for each channel of a positive-feedback loop M.

    M (..., n_w, k, k) maps the signal leaving the break points to the signal arriving at them
    (u_arriving = M u_leaving; for state feedback u = F x, x = P u it is F P at the actuators and P F at
    the sensors). Opening channel i with the others closed gives the SISO loop L_i, and its sensitivity
    1 / (1 + L_i) is the i-th diagonal entry of the multiloop sensitivity S = (I - M)^-1 (both are the
    response at break point i to a disturbance injected there). So L_i = 1 / S_ii - 1. Returns (..., n_w, k).
    """
    k = M.shape[-1]
    S = np.linalg.inv(np.eye(k) - M)
    return 1.0 / np.diagonal(S, axis1=-2, axis2=-1) - 1.0


def sigma_max(H: np.ndarray) -> np.ndarray:
    """Largest singular value over the last two axes (via the smaller Gram matrix; faster than an SVD)."""
    if H.shape[-1] <= H.shape[-2]:
        Gm = np.conj(np.swapaxes(H, -1, -2)) @ H
    else:
        Gm = H @ np.conj(np.swapaxes(H, -1, -2))
    return np.sqrt(np.maximum(np.linalg.eigvalsh(Gm)[..., -1], 0.0))


def _interp_crossings(x_log, f, g=None):
    """Linear interpolation of zero crossings of f along the last axis.

    Returns (t, idx): fractional positions t in [0, 1) within interval idx (NaN where no crossing),
    shape (..., n_w - 1). g, if given, is interpolated at the same points and returned instead of t.
    """
    f0, f1 = f[..., :-1], f[..., 1:]
    cross = (np.sign(f0) != np.sign(f1)) & np.isfinite(f0) & np.isfinite(f1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(cross, f0 / (f0 - f1), np.nan)
    return t


@njit(cache=True)
def _margins_kernel(lw, Lre, Lim, out):  # pragma: no cover - compiled
    """Per row b of L (B, n_w): out[b] = gm_up_db, gm_down_db, w_up, w_down, pm_deg, w_pm (see siso_margins)."""
    nb, nw = Lre.shape
    for b in range(nb):
        k_up, k_dn, w_up, w_dn = np.inf, 0.0, np.nan, np.nan
        pm_best, w_pm = np.inf, np.nan
        ph = math.atan2(Lim[b, 0], Lre[b, 0])
        mag0 = math.hypot(Lre[b, 0], Lim[b, 0])
        f0 = 20.0 * math.log10(mag0 + 1e-300)
        if abs(Lim[b, 0]) < 1e-3 * mag0 and Lre[b, 0] < 0.0:  # L(0+) on the negative real axis
            kk = 1.0 / (-Lre[b, 0])
            if kk > 1.0 and kk < k_up:
                k_up, w_up = kk, math.exp(lw[0])
            elif kk < 1.0 and kk > k_dn:
                k_dn, w_dn = kk, math.exp(lw[0])
        for j in range(nw - 1):
            re1, im1 = Lre[b, j + 1], Lim[b, j + 1]
            d = math.atan2(im1, re1) - math.atan2(Lim[b, j], Lre[b, j])
            d = (d + math.pi) % (2 * math.pi) - math.pi  # np.unwrap's step, in [-pi, pi)
            ph1 = ph + d
            f1 = 20.0 * math.log10(math.hypot(re1, im1) + 1e-300)
            if np.sign(f0) != np.sign(f1) and math.isfinite(f0) and math.isfinite(f1):
                t = f0 / (f0 - f1)
                pc = ph + t * (ph1 - ph)
                pm = math.degrees((pc + math.pi) % (2 * math.pi))
                if pm > 180.0:
                    pm -= 360.0
                if abs(pm) < pm_best:
                    pm_best, w_pm = abs(pm), math.exp(lw[j] + t * (lw[j + 1] - lw[j]))
            g0, g1 = Lim[b, j], im1
            if np.sign(g0) != np.sign(g1):
                t = g0 / (g0 - g1)
                rc = Lre[b, j] + t * (re1 - Lre[b, j])
                if rc < 0.0:
                    kk = 1.0 / (-rc)
                    wc = math.exp(lw[j] + t * (lw[j + 1] - lw[j]))
                    if kk > 1.0 and kk < k_up:
                        k_up, w_up = kk, wc
                    elif kk < 1.0 and kk > k_dn:
                        k_dn, w_dn = kk, wc
            ph, f0 = ph1, f1
        out[b, 0] = 20.0 * math.log10(k_up) if k_up < np.inf else np.inf
        out[b, 1] = -20.0 * math.log10(k_dn) if k_dn > 0.0 else np.inf
        out[b, 2], out[b, 3], out[b, 4], out[b, 5] = w_up, w_dn, pm_best, w_pm


def siso_margins(w, L) -> dict[str, np.ndarray]:
    """Classical gain and phase margins of a SISO loop gain L(jw) on a dense grid w, shape (..., n_w).

    Crossings are located by linear interpolation in log-frequency between grid points (use a dense grid).
    Returns arrays over the leading axes: ``gm_db`` (the smaller of the upward and downward margins, dB),
    ``gm_up_db`` (gain increase to instability, inf if none), ``gm_down_db`` (gain decrease, positive dB,
    inf if none), ``w_gm`` (rad/s, where the worse one sits), ``pm_deg`` (the smallest phase change of either
    sign, |180 deg + angle L| over all crossovers, that puts L on -1; inf if |L| never crosses 1),
    ``w_pm`` (rad/s). The crossing search is a compiled loop over the grid (numba).
    """
    w = np.asarray(w, dtype=float)
    L = np.asarray(L, dtype=complex)
    lead = L.shape[:-1]
    Lf = L.reshape(-1, L.shape[-1])
    out = np.empty((Lf.shape[0], 6))
    _margins_kernel(np.log(w), np.ascontiguousarray(Lf.real), np.ascontiguousarray(Lf.imag), out)
    out = out.reshape(lead + (6,))
    up, dn = out[..., 0], out[..., 1]
    gm = np.minimum(up, dn)
    w_gm = np.where(up <= dn, out[..., 2], out[..., 3])
    w_gm = np.where(np.isfinite(gm), w_gm, np.nan)
    return {"gm_db": gm, "gm_up_db": up, "gm_down_db": dn, "w_gm": w_gm, "pm_deg": out[..., 4],
            "w_pm": out[..., 5]}


def disk_margin_from_alpha(alpha) -> dict[str, np.ndarray]:
    """Balanced (skew 0) disk: gain margin (2+a)/(2-a) in dB (inf for a >= 2), phase margin 2 atan(a/2)."""
    a = np.asarray(alpha, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        dgm = np.where(a < 2.0, 20 * np.log10((2 + a) / (2 - a)), np.inf)
    dpm = np.degrees(2 * np.arctan(a / 2))
    return {"alpha": a, "disk_gm_db": dgm, "disk_pm_deg": dpm}


def _perron_scaling(M: np.ndarray, iters: int = 30) -> np.ndarray:
    """Osborne balancing of |M|: diagonal d with D |M| D^-1 balanced (a good D-scaling starting point)."""
    A = np.abs(M) + 1e-300
    k = A.shape[-1]
    d = np.ones(A.shape[:-1])
    for _ in range(iters):
        S = A * d[..., :, None] / d[..., None, :]
        off = S * (1 - np.eye(k))
        r = off.sum(-1)
        c = off.sum(-2)
        d = d * np.where((r > 0) & (c > 0), c / r, 1.0) ** 0.25  # damped Osborne step
    return d / d[..., :1]


def mu_upper_diag(M: np.ndarray, refine: int = 3) -> np.ndarray:
    """Upper bound of mu for diagonal complex scalar perturbations: min over D>0 of sigma_max(D M D^-1).

    M (..., k, k). Balancing gives a starting D everywhere; the ``refine`` largest values (over the last
    batch axis, usually frequency) are then minimised over log D with Nelder-Mead. For k = 1 this is |M|.
    """
    M = np.asarray(M)
    k = M.shape[-1]
    if k == 1:
        return np.abs(M[..., 0, 0])
    d = _perron_scaling(M)
    Ms = M * d[..., :, None] / d[..., None, :]
    mu = np.minimum(np.linalg.norm(Ms, 2, axis=(-2, -1)), np.linalg.norm(M, 2, axis=(-2, -1)))
    if refine and mu.ndim >= 1:
        from scipy.optimize import minimize

        flat_mu = mu.reshape(-1, mu.shape[-1])
        flat_M = M.reshape(-1, mu.shape[-1], k, k)
        flat_d = d.reshape(-1, mu.shape[-1], k)
        for b in range(flat_mu.shape[0]):
            for j in np.argsort(flat_mu[b])[::-1][:refine]:
                Mj = flat_M[b, j]

                def f(x, Mj=Mj):
                    dd = np.exp(np.concatenate([[0.0], x]))
                    return np.linalg.norm(Mj * dd[:, None] / dd[None, :], 2)

                x0 = np.log(flat_d[b, j, 1:])
                res = minimize(f, x0, method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-10,
                                                                     "maxiter": 400 * k})
                flat_mu[b, j] = min(flat_mu[b, j], res.fun)
        mu = flat_mu.reshape(mu.shape)
    return mu


def bandwidth_phase_delay(w, H) -> dict[str, float]:
    """ADS-33 bandwidth and phase delay of one attitude response H(jw) (SISO, 1-D arrays).

    Phase is unwrapped from the lowest frequency. Returns w180, bandwidth_phase (-135 deg), bandwidth_gain
    (gain at w180 + 6 dB, below w180), bandwidth (the smaller of the two that exist), phase_delay_s (needs
    2 w180 inside the grid), all rad/s or s, NaN where undefined.
    """
    w = np.asarray(w, dtype=float)
    H = np.asarray(H)
    lw = np.log(w)
    ph = np.degrees(np.unwrap(np.angle(H)))
    mag = 20 * np.log10(np.abs(H) + 1e-300)

    def first_cross(y, level, upto=None):
        f = y - level
        t = _interp_crossings(lw, f)
        idx = np.flatnonzero(np.isfinite(t))
        if upto is not None:
            idx = idx[w[idx] <= upto]
            if idx.size == 0:
                return np.nan
            i = idx[-1]
        else:
            if idx.size == 0:
                return np.nan
            i = idx[0]
        return float(np.exp(lw[i] + t[i] * (lw[i + 1] - lw[i])))

    w180 = first_cross(ph, -180.0)
    bw_phase = first_cross(ph, -135.0)
    bw_gain = np.nan
    tau_p = np.nan
    if np.isfinite(w180):
        g180 = np.interp(np.log(w180), lw, mag)
        bw_gain = first_cross(mag, g180 + 6.0, upto=w180)
        w2 = 2 * w180
        if w2 <= w[-1]:
            ph2 = np.interp(np.log(w2), lw, ph)
            tau_p = -(ph2 + 180.0) / (57.3 * w2)
    cands = [b for b in (bw_phase, bw_gain) if np.isfinite(b)]
    bw = min(cands) if cands else np.nan
    return {"w180": w180, "bandwidth_phase": bw_phase, "bandwidth_gain": bw_gain, "bandwidth": bw,
            "phase_delay_s": tau_p}


def sensitivity_metrics(w, S) -> dict[str, np.ndarray]:
    """Peak of |S| (dB) and disturbance-rejection bandwidth (first frequency where |S| rises through -3 dB).

    S (..., n_w). DRB is NaN where |S| does not start below -3 dB at the lowest frequency (no low-frequency
    disturbance rejection, e.g. no integral action) or never crosses it.
    """
    w = np.asarray(w, dtype=float)
    mag = 20 * np.log10(np.abs(S) + 1e-300)
    peak_db = mag.max(-1)
    w_peak = w[np.argmax(mag, -1)]
    f = mag + 3.0
    t = _interp_crossings(np.log(w), f)
    rising = f[..., 1:] > f[..., :-1]
    t = np.where(rising, t, np.nan)
    has = np.isfinite(t).any(-1)
    i = np.argmax(np.isfinite(t), -1)
    ti = np.take_along_axis(np.nan_to_num(t), i[..., None], -1)[..., 0]
    lw = np.log(w)
    drb = np.where(has & (mag[..., 0] < -3.0), np.exp(lw[i] + ti * (lw[np.minimum(i + 1, w.size - 1)] - lw[i])),
                   np.nan)
    return {"peak_db": peak_db, "w_peak": w_peak, "drb": drb}


def hinf_norm_ss(A, E, C, tol: float = 1e-8) -> tuple[float, float]:
    """H-infinity norm of the strictly proper C (sI - A)^-1 E and its peak frequency (rad/s).

    inf if A is not Hurwitz. Boyd-Balakrishnan-Bruinsma iteration on the Hamiltonian
    H(g) = [[A, E E'/g], [-C'C/g, -A']], whose imaginary-axis eigenvalues j w are exactly the
    frequencies where sigma_max = g.
    """
    A, E, C = (np.asarray(x, dtype=float) for x in (A, E, C))
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return float("inf"), float("nan")
    lam = np.linalg.eigvals(A)
    wc = np.unique(np.concatenate([[0.0], np.abs(lam), np.abs(lam.imag)]))
    wg = np.concatenate([wc, frequency_grid(1e-3, 1e4, 200)])

    def smax(wv):
        H = ss_freqresp(A, E, C, np.zeros((C.shape[0], E.shape[1])), np.atleast_1d(wv))
        return np.linalg.norm(H, 2, axis=(-2, -1))

    sv = smax(wg)
    i = int(np.argmax(sv))
    g_lo, w_peak = float(sv[i]), float(wg[i])
    EE, CC = E @ E.T, C.T @ C
    for _ in range(60):
        g = g_lo * (1 + 2 * tol)
        Ham = np.block([[A, EE / g], [-CC / g, -A.T]])
        ev = scipy.linalg.eigvals(Ham)
        scale = max(1.0, np.max(np.abs(ev)))
        im = np.sort(np.abs(ev[np.abs(ev.real) < 1e-7 * scale].imag))
        im = np.unique(np.round(im, 12))
        if im.size == 0:
            break
        if im.size == 1:
            mids = im
        else:
            mids = np.sqrt(im[:-1] * im[1:]) if im[0] > 0 else 0.5 * (im[:-1] + im[1:])
        sm = smax(np.concatenate([mids, im]))
        j = int(np.argmax(sm))
        if sm[j] <= g_lo * (1 + tol):
            break
        g_lo, w_peak = float(sm[j]), float(np.concatenate([mids, im])[j])
    return g_lo, w_peak
