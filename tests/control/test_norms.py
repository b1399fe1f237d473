"""Our H-infinity and H2 norms against python-control/slycot, direct frequency sweeps and closed forms."""

import control
import numpy as np
import pytest
import scipy.linalg as sla

from heliid.control.norms import h2_norm, hinf_norm, sigma_max


def _stable_random(rng, n, m, p):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.1 + rng.uniform()) * np.eye(n)
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m))


@pytest.mark.parametrize("n,m,p", [(1, 1, 1), (3, 2, 4), (6, 3, 1), (9, 3, 12), (20, 4, 2)])
def test_matches_slycot_ab13dd(n, m, p):
    rng = np.random.default_rng(n * 100 + m * 10 + p)
    for _ in range(3):
        A, B, C, D = _stable_random(rng, n, m, p)
        ours = hinf_norm(A, B, C, D)
        ref = control.norm(control.ss(A, B, C, D), "inf", tol=1e-12)  # default method: slycot ab13dd
        assert ours == pytest.approx(ref, rel=1e-8)


def test_nonsquare_peak_is_a_true_peak():
    rng = np.random.default_rng(7)
    A, B, C, D = _stable_random(rng, 5, 1, 3)
    val, w = hinf_norm(A, B, C, D, return_frequency=True)
    grid = np.concatenate([[0.0], np.logspace(-3, 3, 4000)])
    sweep = max(sigma_max(A, B, C, D, x) for x in grid)
    assert val >= sweep * (1 - 1e-12)  # never below what a sweep sees
    assert sigma_max(A, B, C, D, w) == pytest.approx(val, rel=1e-9)


@pytest.mark.parametrize("zeta", [1e-3, 1e-6, 1e-8])
def test_very_sharp_resonance(zeta):
    wn = 37.0
    A = np.array([[0.0, 1.0], [-wn**2, -2 * zeta * wn]])
    B = np.array([[0.0], [wn**2]])
    C = np.array([[1.0, 0.0]])
    exact = 1.0 / (2 * zeta * np.sqrt(1 - zeta**2))  # peak of wn^2 / (s^2 + 2 zeta wn s + wn^2)
    val, w = hinf_norm(A, B, C, 0.0, return_frequency=True)
    assert val == pytest.approx(exact, rel=1e-8)
    assert w == pytest.approx(wn * np.sqrt(1 - 2 * zeta**2), rel=1e-6)


def test_sharp_resonance_buried_in_a_larger_system():
    # a lightly damped mode next to a well damped dominant one; a coarse sweep misses the peak
    rng = np.random.default_rng(3)
    wn, zeta = 123.4, 1e-5
    A = sla.block_diag([[0, 1], [-wn**2, -2 * zeta * wn]], -np.diag([1.0, 2.0, 5.0]))
    B = rng.standard_normal((5, 2))
    C = rng.standard_normal((3, 5))
    ref = control.norm(control.ss(A, B, C, np.zeros((3, 2))), "inf", tol=1e-12)
    assert hinf_norm(A, B, C, np.zeros((3, 2))) == pytest.approx(ref, rel=1e-7)


def test_unstable_is_infinite_and_static_gain():
    assert hinf_norm(np.array([[0.5]]), [[1.0]], [[1.0]], [[0.0]]) == np.inf
    A = -np.eye(2)
    assert hinf_norm(A, np.zeros((2, 1)), np.zeros((1, 2)), [[3.0]]) == pytest.approx(3.0)


def test_h2_against_python_control_and_closed_form():
    rng = np.random.default_rng(11)
    A, B, C, _ = _stable_random(rng, 6, 2, 3)
    ref = control.norm(control.ss(A, B, C, 0), 2)
    assert h2_norm(A, B, C) == pytest.approx(ref, rel=1e-9)
    assert h2_norm([[-2.0]], [[1.0]], [[3.0]]) == pytest.approx(3.0 / np.sqrt(4.0))  # c b / sqrt(-2a)
    assert h2_norm(A, B, C, np.ones((3, 2))) == np.inf
