"""The rhs's sin/cos polynomial (|x| < 0.8 rad) against long-double sin/cos and libm, both branches."""

import math

import numpy as np
from numba import njit

from heliid.model.dynamics import _sincos


@njit(cache=True)
def _both(xs):
    out = np.empty((xs.size, 2))
    for i in range(xs.size):
        s, c = _sincos(xs[i])
        out[i, 0] = s
        out[i, 1] = c
    return out


def test_polynomial_branch_within_1_5_ulp_of_exact_and_1_ulp_of_libm():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-0.8, 0.8, 200_000), np.linspace(-0.8, 0.8, 20_001)[1:-1],
                        np.geomspace(1e-300, 0.79, 2000), [np.nextafter(0.8, 0.0)]])
    got = _both(x)
    xl = x.astype(np.longdouble)
    exact_s, exact_c = np.sin(xl), np.cos(xl)
    assert np.max(np.abs(got[:, 0] - exact_s) / np.spacing(np.abs(got[:, 0]))) <= 1.0
    assert np.max(np.abs(got[:, 1] - exact_c) / np.spacing(got[:, 1])) <= 1.5
    assert np.max(np.abs(got[:, 0] - np.sin(x)) / np.spacing(np.abs(np.sin(x)))) <= 1.0
    assert np.max(np.abs(got[:, 1] - np.cos(x)) / np.spacing(np.cos(x))) <= 1.0


def test_large_angles_are_libm_exactly():
    x = np.array([0.8, -0.8, 1.0, -2.5, 3.2, 100.0, -7.0])
    got = _both(x)
    for xi, (s, c) in zip(x, got):
        assert s == math.sin(xi) and c == math.cos(xi)
