"""Parameter statistics of a frequency-domain fit and automatic structure reduction.

Fisher information of the CIFER cost. The cost is treated as a weighted least-squares likelihood with,
per pair, n_w = 20 independent frequency points (the normalisation the cost itself uses), each with a
magnitude and a phase residual; the residual variance is estimated from the cost at the optimum::

    s^2 = sum_pairs J_pair / (2 * 20 * n_pairs - n_free)
    F   = Jr' Jr / s^2   (Jr: d residual / d theta of the residual whose squares sum to sum_pairs J_pair)
    cov = F^-1,   CR_i = sqrt(cov_ii),   I_i = 1 / sqrt(F_ii)      (reported in % of |theta_i|)

CR is the Cramer-Rao bound (all parameters free), I the insensitivity (parameter alone). Acceptance
(PRACTICE.md): CR <= 20 %, I <= 10 %. Reduction drops the worst offender, refits and repeats.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from heliid.ident.fit import StateSpaceFit, fit_statespace

__all__ = ["FitStats", "fit_statistics", "reduce_structure", "CR_MAX_PERCENT", "INSENS_MAX_PERCENT", "N_W"]

CR_MAX_PERCENT = 20.0
INSENS_MAX_PERCENT = 10.0
N_W = 20


@dataclass
class FitStats:
    names: list[str]
    values: np.ndarray
    covariance: np.ndarray
    cr: np.ndarray  # absolute Cramer-Rao bound (1 sigma)
    insensitivity: np.ndarray  # absolute
    cost: dict[str, float]
    J_ave: float

    @property
    def cr_percent(self) -> np.ndarray:
        return 100.0 * self.cr / np.maximum(np.abs(self.values), 1e-300)

    @property
    def insensitivity_percent(self) -> np.ndarray:
        return 100.0 * self.insensitivity / np.maximum(np.abs(self.values), 1e-300)

    @property
    def correlation(self) -> np.ndarray:
        d = np.sqrt(np.maximum(np.diag(self.covariance), 1e-300))
        with np.errstate(invalid="ignore"):
            c = self.covariance / np.outer(d, d)
        return np.where(np.isfinite(c), c, 0.0)

    def table(self) -> list[dict[str, Any]]:
        return [{"name": n, "value": float(v), "cr": float(c), "cr_percent": float(cp),
                 "insensitivity_percent": float(ip)}
                for n, v, c, cp, ip in zip(self.names, self.values, self.cr, self.cr_percent,
                                           self.insensitivity_percent)]


def fit_statistics(fit: StateSpaceFit) -> FitStats:
    """Cramer-Rao bounds, insensitivities and correlations at the optimum of ``fit``."""
    n_pairs = len(fit.pairs)
    # the fit's residual is scaled by 1/sqrt(n_pairs) (squares sum to J_ave): undo to sum over pairs
    Jr = fit.jacobian * np.sqrt(n_pairs)
    total = float(fit.J_ave * n_pairs)
    n_free = Jr.shape[1]
    dof = max(2 * N_W * n_pairs - n_free, 1)
    s2 = max(total / dof, 1e-12)
    info = Jr.T @ Jr / s2
    diag = np.diag(info).copy()
    dead = diag <= 1e-14 * max(float(diag.max()), 1e-300)  # parameters the cost does not see at all
    live = ~dead
    cov = np.full(info.shape, 0.0)
    if np.any(live):
        sub = info[np.ix_(live, live)]
        # invert via scaled eigen-decomposition: tiny eigenvalues (unidentifiable combinations) give huge CR
        d = 1.0 / np.sqrt(np.diag(sub))
        ev, V = np.linalg.eigh(sub * np.outer(d, d))
        ev = np.maximum(ev, 1e-15 * ev.max())
        cov[np.ix_(live, live)] = (V / ev) @ V.T * np.outer(d, d)
    cov = 0.5 * (cov + cov.T)
    cov[dead, dead] = np.inf
    insens = np.where(dead, np.inf, 1.0 / np.sqrt(np.maximum(diag, 1e-300)))
    cr = np.sqrt(np.maximum(np.diag(cov), 0.0))
    s = fit.structure
    vals = np.array([s.param(n).value for n in s.free_names])
    return FitStats(list(s.free_names), vals, cov, cr, insens, dict(fit.cost), fit.J_ave)


def reduce_structure(fit: StateSpaceFit, cr_max: float = CR_MAX_PERCENT, insens_max: float = INSENS_MAX_PERCENT,
                     max_steps: int = 20, progress: Callable[[float], None] | None = None, **fit_kwargs
                     ) -> tuple[StateSpaceFit, FitStats, list[dict[str, Any]]]:
    """Drop the worst parameter (largest insensitivity above ``insens_max``, else largest CR above
    ``cr_max``), refit, repeat. A removable parameter (a derivative) is fixed at zero (at its physical
    prior where it has one, ``Param.prior``: A_b, B_a), a structural one (time constant, control power,
    delay) at its fitted value. Returns the final fit, stats and a log.
    """
    stats = fit_statistics(fit)
    log: list[dict[str, Any]] = [_entry(0, None, "initial fit", fit, stats)]
    for step in range(1, max_steps + 1):
        ip, cp = stats.insensitivity_percent, stats.cr_percent
        if np.any(ip > insens_max):
            k = int(np.argmax(ip))
            reason = f"insensitivity {ip[k]:.1f} % > {insens_max:g} %"
        elif np.any(cp > cr_max):
            k = int(np.argmax(cp))
            reason = f"Cramer-Rao bound {cp[k]:.1f} % > {cr_max:g} %"
        else:
            break
        name = stats.names[k]
        if len(stats.names) <= 1:
            break
        q = fit.structure.param(name)
        s = fit.structure.fix([name], to_zero=q.removable)
        fit = fit_statespace(fit.frf, s, pairs=fit.pairs, **fit_kwargs)
        stats = fit_statistics(fit)
        action = (f"fixed at its physical prior {q.prior:.6g}" if q.removable and q.prior is not None
                  else "fixed at 0" if q.removable else f"fixed at {q.value:.6g}")
        log.append(_entry(step, name, f"{reason}: {action}", fit, stats))
        if progress is not None:
            progress(step / max_steps)
    return fit, stats, log


def _entry(step, dropped, reason, fit, stats) -> dict[str, Any]:
    return {"step": step, "dropped": dropped, "reason": reason, "J_ave": float(fit.J_ave),
            "n_free": len(stats.names),
            "worst_cr_percent": float(np.max(stats.cr_percent)) if len(stats.names) else 0.0,
            "worst_insensitivity_percent": float(np.max(stats.insensitivity_percent)) if len(stats.names) else 0.0}
