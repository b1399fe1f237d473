"""Warm-started inflow solve and rhs_warm: same root as the cold solve (scipy brentq as the oracle), same xdot."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from heliid.model import HelicopterParams, outputs, rhs, trim
from heliid.model.dynamics import inflow_solve, inflow_solve_warm, rhs_warm
from heliid.model.states import N_OUTPUTS, Y_K_GROUND, Y_VI

PAR = HelicopterParams.paper()
K, TWO_RHO_A = 23.8, 2 * 1.225 * math.pi * 0.82**2


def _root(c0, mu2, w_r, k):
    """The momentum/blade-element root by bracketing (valid where g is monotone)."""
    kk, cc = K * k / TWO_RHO_A, K * c0 / TWO_RHO_A

    def g(v):
        return v * math.sqrt(mu2 + (w_r - v) ** 2 + 1e-14) + kk * v - cc
    return brentq(g, -60.0, 60.0, xtol=1e-14, rtol=1e-15)


def test_warm_start_finds_the_cold_root_from_any_guess():
    rng = np.random.default_rng(3)
    n_warm = 0
    for _ in range(400):
        mu2 = rng.choice([0.0, rng.uniform(0, 4), rng.uniform(0, 200)])
        w_r, c0, k = rng.uniform(-8, 8), rng.uniform(-5, 15), rng.uniform(0.6, 1.0)
        T0, v0 = inflow_solve(c0, mu2, w_r, K, TWO_RHO_A, k)
        kk = K * k / TWO_RHO_A
        unique = abs(w_r) < kk or w_r * w_r <= 8 * mu2
        if unique:
            assert v0 == pytest.approx(_root(c0, mu2, w_r, k), abs=1e-11)
        for guess in (v0 * rng.uniform(0.5, 1.5), v0 + 1e-4, -v0, math.nan, 30.0):
            T, v = inflow_solve_warm(c0, mu2, w_r, K, TWO_RHO_A, k, guess)
            assert abs(v - v0) < 1e-12 * max(1.0, abs(v0)), (mu2, w_r, c0, k, guess)
            assert abs(T - T0) < 1e-10 * max(1.0, abs(T0))
            n_warm += unique
    assert n_warm > 500  # the warm path was really taken


def test_non_unique_region_falls_back_to_the_cold_start_exactly():
    # steep descent through the disc (w_r >> kk, no edgewise flow): here g has three roots
    c0, mu2, w_r, k = 13.05, 0.0, 12.0, 1.0
    kk, cc = K * k / TWO_RHO_A, K * c0 / TWO_RHO_A
    v = np.linspace(0.0, 20.0, 20001)
    g = v * np.abs(w_r - v) + kk * v - cc
    assert np.count_nonzero(np.diff(np.sign(g))) == 3
    cold = inflow_solve(c0, mu2, w_r, K, TWO_RHO_A, k)
    for guess in (5.0, 11.3, 12.3):  # each near a different root: a warm start would pick it
        assert inflow_solve_warm(c0, mu2, w_r, K, TWO_RHO_A, k, guess) == cold


def test_rhs_warm_equals_rhs_to_round_off_and_returns_the_inflows():
    rng = np.random.default_rng(5)
    pv = PAR.to_vector()
    tp = trim(PAR, height=3.0)
    a, b, out = np.empty(23), np.empty(23), np.empty(N_OUTPUTS)
    for _ in range(200):
        x = tp.x + rng.normal(0, 1, 23) * np.r_[[1, 1, 0.5], [3] * 3, [0.2] * 3, [0.5] * 3, [0.02] * 2,
                                                   [0.01], [0.02] * 4, [0.2] * 4]
        u = tp.u + rng.normal(0, 0.02, 4)
        wind = rng.normal(0, 3, 3)
        rhs(x, u, wind, pv, a)
        warm = np.array([math.nan, math.nan])
        rhs_warm(x, u, wind, pv, b, warm)
        np.testing.assert_array_equal(a, b)  # NaN guess: exactly the cold rhs
        outputs(x, u, wind, pv, out)
        assert warm[0] * out[Y_K_GROUND] == pytest.approx(out[Y_VI], rel=1e-14, abs=1e-14)  # v_mom * k_ge = v_i
        for f in (1.0, 1.001, 0.9):
            w = warm * f
            rhs_warm(x, u, wind, pv, b, w)
            scale = 1.0 + np.abs(a)
            assert np.max(np.abs(a - b) / scale) < 1e-12
