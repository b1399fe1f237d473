"""Right-hand side: inflow solve against closed-form momentum theory, hover balance, free fall, symmetry."""

import math

import numpy as np
import pytest

from heliid.model import HelicopterParams, outputs, rhs
from heliid.model.dynamics import ground_effect_factor, inflow_solve
from heliid.model.states import N_OUTPUTS, Y_THRUST, Y_VI

PAR = HelicopterParams.paper()


def test_inflow_hover_closed_form():
    # hover (mu = w_r = 0): v^2 = T / (2 rho A) exactly and T = K (c0 - v)
    K, two_rho_A, c0 = 23.8, 2 * 1.225 * math.pi * 0.82**2, 6.9
    T, v = inflow_solve(c0, 0.0, 0.0, K, two_rho_A, 1.0)
    assert abs(v * v - T / two_rho_A) < 1e-10 and abs(T - K * (c0 - v)) < 1e-10


@pytest.mark.parametrize("mu2,w_r,c0,k", [(25.0, 0.0, 7.0, 1.0), (100.0, 1.0, 8.0, 0.9), (1.0, -2.0, 5.0, 0.7),
                                           (0.0, 1.5, 6.0, 1.0), (4.0, 0.3, -3.0, 1.0)])
def test_inflow_satisfies_errata_eq8(mu2, w_r, c0, k):
    K, two_rho_A = 23.8, 2 * 1.225 * math.pi * 0.82**2
    T, v = inflow_solve(c0, mu2, w_r, K, two_rho_A, k)
    vhat2 = mu2 + w_r * (w_r - 2 * v)
    vi2 = math.sqrt((vhat2 / 2) ** 2 + (T / two_rho_A) ** 2) - vhat2 / 2   # ERRATA eq. 8, as printed there
    assert abs(v * v - vi2) < 1e-9
    assert abs(T - K * (c0 - k * v)) < 1e-9
    assert np.sign(v) == np.sign(T)


def test_ground_effect_finite_and_monotone():
    R = 0.82
    z = np.linspace(0.0, 20.0, 400)
    k = np.array([ground_effect_factor(zz, R, 1.0) for zz in z])
    assert np.all(np.isfinite(k)) and np.all(k > 0) and np.all(np.diff(k) >= 0)
    assert abs(ground_effect_factor(1e4, R, 1.0) - 1.0) < 1e-7
    assert ground_effect_factor(0.45, R, 0.0) == 1.0
    # Hayden's fit (un-normalised) at z = 2R: 1/(0.9926 + 0.03794)
    assert abs(ground_effect_factor(2 * R, R, 1.0) - 0.9926 / (0.9926 + 0.03794)) < 1e-15


def _hover_guess():
    x = np.zeros(23)
    x[2] = -50.0
    return x


def test_outputs_thrust_consistent_with_hover_momentum():
    x = _hover_guess()
    u = np.array([0.0, 0.0, 0.0, 0.02])
    x[18] = 0.02
    out = np.empty(N_OUTPUTS)
    outputs(x, u, np.zeros(3), PAR.replace(ge_scale=0.0).to_vector(), out)   # strictly out of ground effect
    T, vi = out[Y_THRUST], out[Y_VI]
    assert abs(vi * vi - T / (2 * PAR.rho * math.pi * PAR.R_mr**2)) < 1e-8 * vi * vi
    theta = PAR.k_col * 0.02
    K = PAR.rho * PAR.omega_mr * PAR.R_mr**2 * PAR.a_mr * PAR.b_mr * PAR.c_mr / 4
    assert abs(T - K * (2 / 3 * PAR.omega_mr * PAR.R_mr * theta - vi)) < 1e-8


def test_wind_ned_equals_body_wind_rotated():
    from heliid.model import rhs_body_wind, rotation_nb

    rng = np.random.default_rng(1)
    x = rng.normal(scale=0.2, size=23)
    x[2] = -3.0
    u = rng.normal(scale=0.05, size=4)
    w_ned = np.array([2.0, -1.0, 0.5])
    a, b = np.empty(23), np.empty(23)
    rhs(x, u, w_ned, PAR.to_vector(), a)
    rhs_body_wind(x, u, rotation_nb(x[6], x[7], x[8]).T @ w_ned, PAR.to_vector(), b)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_rhs_finite_over_a_wide_random_envelope():
    # upside down, vortex ring, negative collective, on/below the ground, strong wind: never NaN/inf
    rng = np.random.default_rng(0)
    pv = PAR.to_vector()
    xdot = np.empty(23)
    scale = np.array([10, 10, 2, 15, 15, 15, 2, 1.2, 3, 5, 5, 5, .3, .3, .5, .3, .3, .4, .06, 3, 3, 3, 1])
    for _ in range(20000):
        x = rng.normal(size=23) * scale
        x[2] = -abs(x[2]) * rng.choice([0.1, 1.0, 10.0])
        rhs(x, rng.normal(size=4) * [0.3, 0.3, 0.5, 0.06], rng.normal(size=3) * 5, pv, xdot)
        assert np.all(np.isfinite(xdot))


def test_inflow_newton_converges_everywhere():
    rng = np.random.default_rng(1)
    K, a = 23.8, 2 * 1.225 * math.pi * 0.82**2
    for _ in range(20000):
        c0, w_r, k = rng.normal() * 15, rng.normal() * 10, rng.uniform(0.3, 1.0)
        mu2 = (rng.normal() * 20) ** 2 * rng.choice([0.0, 1.0])
        T, v = inflow_solve(c0, mu2, w_r, K, a, k)
        assert abs(v * math.sqrt(mu2 + (w_r - v) ** 2 + 1e-14) - T / a) < 1e-9
        assert abs(T - K * (c0 - k * v)) < 1e-9
