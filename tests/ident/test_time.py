"""Equation error and output error on synthetic linear systems with known truth (fixed seeds)."""

import numpy as np
import pandas as pd
import pytest

from heliid.errors import IdentificationError
from heliid.ident.time import (
    EquationError,
    OutputError,
    as_structure,
    matrix_structure,
    regress,
    simulate_linear,
    smooth_derivative,
    stepwise_regression,
)

A2 = np.array([[-1.2, 0.9], [-4.0, -2.0]])
B2 = np.array([[0.3], [-6.0]])
C2 = np.eye(2)
D2 = np.zeros((2, 1))
TRUE2 = np.array([-1.2, 0.9, -4.0, -2.0, 0.3, -6.0])


def multisine(t, rng, amp=0.03, freqs=(0.1, 0.23, 0.41, 0.7, 1.1, 1.7, 2.3)):
    return sum(amp * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) for f in freqs)


def sampled_flight(A, B, C, D, u_fn, T=30.0, dt=0.02, x0=None, seed=0, noise=None):
    """Simulate at 1 ms (ZOH on a smooth input, i.e. nearly continuous) and sample at dt, plus noise."""
    rng = np.random.default_rng(seed)
    tf = np.arange(0, T, 1e-3)
    u = np.atleast_2d(u_fn(tf, rng)).reshape(len(tf), -1)
    y = simulate_linear(A, B, C, D, u, 1e-3, x0=x0)
    k = int(round(dt / 1e-3))
    t, u, y = tf[::k], u[::k], y[::k]
    if noise is not None:
        y = y + rng.normal(0.0, noise, y.shape)
    return t, u, y


def test_regress_matches_closed_form_and_cr_covers_truth():
    rng = np.random.default_rng(1)
    X = np.column_stack([rng.normal(size=500), rng.normal(size=500), np.ones(500)])
    theta = np.array([2.0, -0.5, 0.3])
    z = X @ theta + rng.normal(0, 0.1, 500)
    res = regress(X, z, ["a", "b", "bias"])
    np.testing.assert_allclose(res.theta, np.linalg.solve(X.T @ X, X.T @ z), rtol=1e-10)
    s2 = np.sum((z - X @ res.theta) ** 2) / (500 - 3)
    np.testing.assert_allclose(res.cov, s2 * np.linalg.inv(X.T @ X), rtol=1e-8)
    assert np.all(np.abs(res.theta - theta) < 3 * res.cr)
    assert res.r2 > 0.99


def test_regress_cr_coverage_over_seeds():
    """About 95 % of 2-sigma intervals must contain the truth (statistical check, 200 fixed seeds)."""
    hits = 0
    for seed in range(200):
        rng = np.random.default_rng(seed)
        X = np.column_stack([rng.normal(size=100), np.ones(100)])
        z = X @ [1.5, -0.2] + rng.normal(0, 0.3, 100)
        r = regress(X, z, ["a", "bias"])
        hits += abs(r.theta[0] - 1.5) < 2 * r.cr[0]
    assert 0.90 <= hits / 200 <= 0.99


def test_stepwise_picks_true_regressors():
    rng = np.random.default_rng(2)
    n = 2000
    X = rng.normal(size=(n, 6))
    X[:, 5] = 0.3 * X[:, 0] + rng.normal(size=n)  # correlated decoy
    z = 1.0 * X[:, 0] - 0.7 * X[:, 3] + 0.4 + rng.normal(0, 0.2, n)
    names = ["x0", "x1", "x2", "x3", "x4", "x5", "bias"]
    res = stepwise_regression(np.column_stack([X, np.ones(n)]), z, names)
    assert sorted(res.names) == ["bias", "x0", "x3"]
    assert abs(res.value("x0") - 1.0) < 3 * res.cr[res.names.index("x0")]
    assert [s["name"] for s in res.steps if s["action"] == "add"] == ["x0", "x3"] or \
           [s["name"] for s in res.steps if s["action"] == "add"] == ["x3", "x0"]


def test_smooth_derivative_of_sine():
    dt = 0.01
    t = np.arange(0, 10, dt)
    xs, xd = smooth_derivative(np.sin(2 * t)[:, None], dt, 0.2)
    np.testing.assert_allclose(xd[30:-30, 0], 2 * np.cos(2 * t[30:-30]), atol=2e-4)


def _frame(t, y, u):
    return pd.DataFrame({"time": t, "a": y[:, 0], "q": y[:, 1], "e": u[:, 0]})


def test_equation_error_recovers_derivatives_within_3cr():
    t, u, y = sampled_flight(A2, B2, C2, D2, lambda tf, rng: multisine(tf, rng), x0=[0.05, 0],
                             noise=[0.001, 0.005])
    res = EquationError(["a", "q"], ["e"]).fit(_frame(t, y, u))
    for st, truth in (("a", [-1.2, 0.9, 0.3]), ("q", [-4.0, -2.0, -6.0])):
        eq = res.equations[st]
        assert np.all(np.abs(eq.theta[:3] - truth) < 3 * eq.cr[:3]), (st, eq.theta, eq.cr)
    np.testing.assert_allclose(res.A, A2, rtol=0.03, atol=0.02)


def test_equation_error_stepwise_drops_absent_regressor():
    A = np.array([[-1.0, 0.0], [-10.0, -2.0]])  # a does not depend on q
    B = np.array([[3.0], [-6.0]])
    t, u, y = sampled_flight(A, B, C2, D2, lambda tf, rng: multisine(tf, rng), noise=[0.001, 0.005], seed=3)
    res = EquationError(["a", "q"], ["e"], stepwise=True).fit(_frame(t, y, u))
    assert sorted(res.equations["a"].names) == ["a", "bias", "e"]
    assert sorted(res.equations["q"].names) == ["a", "bias", "e", "q"]


def test_equation_error_bad_input():
    t = np.r_[np.arange(0, 1, 0.01), 1.5 + np.arange(0, 1, 0.01)]
    df = pd.DataFrame({"time": t, "a": 0 * t, "q": 0 * t, "e": 0 * t})
    with pytest.raises(IdentificationError, match="uniform"):
        EquationError(["a", "q"], ["e"]).fit(df)
    with pytest.raises(IdentificationError, match="no state channel"):
        EquationError(["a", "zz"], ["e"]).fit(df.iloc[:50])


def test_output_error_recovers_parameters_within_3cr():
    t, u, y = sampled_flight(A2, B2, C2, D2, lambda tf, rng: multisine(tf, rng), x0=[0.05, 0],
                             noise=[0.002, 0.01], seed=4)
    y = y + [0.01, -0.02]  # output biases to be estimated
    st = matrix_structure(A2 * 1.3, B2 * 0.8, C2, D2)
    res = OutputError(st).fit(t, u, y)
    assert res.converged
    assert np.all(np.abs(res.theta - TRUE2) < 3 * res.cr), (res.theta - TRUE2) / res.cr
    np.testing.assert_allclose(np.sqrt(res.R), [0.002, 0.01], rtol=0.1)
    np.testing.assert_allclose(res.by, [0.01, -0.02], atol=3e-3)
    assert res.iterations >= 2


def test_output_error_unstable_plant_with_windows_and_mfg_structure():
    # unstable 2-state (hover-like pitch): x' = [[0.4, 1], [-0.8, -1.5]]... plus one unstable pole
    A = np.array([[0.0, 1.0], [0.6, -1.8]])
    B = np.array([[0.0], [5.0]])
    assert np.max(np.linalg.eigvals(A).real) > 0.2

    class MFG:  # the frequency-domain structure convention M x' = F x + G u, y = H0 x + H1 x'
        parameter_names = ["Mq", "Mtheta", "Mde"]

        def matrices(self, th):
            M = np.eye(2)
            F = np.array([[0.0, 1.0], [th[1], th[0]]])
            G = np.array([[0.0], [th[2]]])
            return M, F, G, np.eye(2), np.zeros((2, 2))

    t, u, y = sampled_flight(A, B, C2, D2, lambda tf, rng: multisine(tf, rng, 0.02), T=40, noise=[0.002, 0.01],
                             seed=5)
    with pytest.raises(IdentificationError, match="diverged"):  # a +30 1/s pole over 40 s overflows
        OutputError(MFG(), theta0=[-1.0, 900.0, 4.0], window_s=None).fit(t, u, y)
    res = OutputError(MFG(), theta0=[-1.0, 0.3, 4.0], window_s=4.0).fit(t, u, y)
    truth = np.array([-1.8, 0.6, 5.0])
    assert np.all(np.abs(res.theta - truth) < 3 * res.cr), (res.theta - truth) / res.cr
    assert res.x0s.shape == (10, 2)


def test_fixed_parameters_are_held_and_have_zero_cr():
    t, u, y = sampled_flight(A2, B2, C2, D2, lambda tf, rng: multisine(tf, rng), noise=[0.002, 0.01], seed=6)
    st = matrix_structure(A2 * 1.1, B2, C2, D2)
    res = OutputError(st, fixed=[st.names[-1]]).fit(t, u, y)
    assert res.theta[-1] == B2[1, 0] and res.cr[-1] == 0.0


def test_as_structure_needs_names():
    with pytest.raises(IdentificationError, match="names"):
        as_structure(lambda th: (A2, B2, C2, D2))
    st = as_structure(lambda th: (th[0] * A2, B2, C2, D2), names=["k"], theta0=[1.0])
    np.testing.assert_allclose(st.abcd([2.0])[0], 2 * A2)


def test_discretize_matches_scipy_expm():
    import scipy.linalg

    from heliid.ident.time import discretize

    rng = np.random.default_rng(7)
    A = rng.normal(size=(9, 9)) * 5
    B = rng.normal(size=(9, 4))
    Phi, Gam = discretize(A, B, 0.02)
    M = np.zeros((13, 13))
    M[:9, :9], M[:9, 9:] = A, B
    E = scipy.linalg.expm(M * 0.02)
    np.testing.assert_allclose(Phi, E[:9, :9], rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(Gam, E[:9, 9:], rtol=1e-12, atol=1e-13)


def _servo_filtered(u, dt, wn, zeta):
    """The input through a second-order servo wn^2 / (s^2 + 2 zeta wn s + wn^2), by scipy (the oracle)."""
    import scipy.signal

    sys = scipy.signal.TransferFunction([wn * wn], [1.0, 2 * zeta * wn, wn * wn])
    t = np.arange(len(u)) * dt
    return scipy.signal.lsim(sys, u.ravel(), t)[1][:, None]


@pytest.mark.parametrize("with_servo", [True, False])
def test_output_error_with_known_series_servo(with_servo):
    # the plant is driven through a known servo (8 rad/s, inside the band of the input): with the servo in
    # the structure the plant's parameters are recovered; ignoring it biases them far beyond their bounds
    rng = np.random.default_rng(6)
    tf = np.arange(0, 30.0, 1e-3)
    u = np.atleast_2d(multisine(tf, rng)).reshape(-1, 1)
    us = _servo_filtered(u, 1e-3, 8.0, 0.6)
    y = simulate_linear(A2, B2, C2, D2, us, 1e-3)[::20] + rng.normal(0.0, [0.002, 0.01], (len(tf[::20]), 2))
    t, u = tf[::20], u[::20]
    st = matrix_structure(A2 * 1.3, B2 * 0.8, C2, D2, inputs=["u0"],
                          actuators={"u0": (8.0, 0.6, 2)} if with_servo else None)
    res = OutputError(st).fit(t, u, y)
    z = (res.theta - TRUE2) / res.cr
    if with_servo:
        assert res.converged
        assert np.all(np.abs(z) < 3), z
        assert res.x0s.shape[1] == 4  # the servo's position and rate follow the structure's states
        assert res.A.shape == (2, 2)  # the matrices are the structure's own
    else:
        assert np.max(np.abs(z)) > 10, z
