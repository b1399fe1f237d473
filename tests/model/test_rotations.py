"""Rotation matrix (eq. 2) and Euler rates (eq. 4) against scipy and the kinematic identity dR/dt = R [w]x."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from heliid.model.rotations import euler_rate_matrix, euler_rates, rotation_nb, rotation_nb_into

rng = np.random.default_rng(3)
ANGLES = [(rng.uniform(-np.pi, np.pi), rng.uniform(-1.4, 1.4), rng.uniform(-np.pi, np.pi)) for _ in range(20)]


@pytest.mark.parametrize("phi,theta,psi", ANGLES)
def test_rotation_matches_scipy(phi, theta, psi):
    ref = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
    np.testing.assert_allclose(rotation_nb(phi, theta, psi), ref, atol=1e-14)
    out = np.empty((3, 3))
    rotation_nb_into(phi, theta, psi, out)
    np.testing.assert_allclose(out, ref, atol=1e-14)


def _skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


@pytest.mark.parametrize("phi,theta,psi", ANGLES)
def test_euler_rates_reproduce_dR_dt(phi, theta, psi):
    w = rng.normal(size=3)
    rates = euler_rate_matrix(phi, theta) @ w
    np.testing.assert_allclose(euler_rates(phi, theta, *w), rates, atol=1e-12)
    h = 1e-6
    e = np.array([phi, theta, psi])
    dR = (rotation_nb(*(e + h * rates)) - rotation_nb(*(e - h * rates))) / (2 * h)
    R = rotation_nb(phi, theta, psi)
    np.testing.assert_allclose(dR, R @ _skew(w), atol=1e-7)


def test_body_to_ned_direction():
    # nose pitched up 90 deg-ish: body x points up (NED -z)
    R = rotation_nb(0.0, np.pi / 2 - 1e-9, 0.0)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 0, -1], atol=1e-8)
    # heading east: body x points east
    np.testing.assert_allclose(rotation_nb(0.0, 0.0, np.pi / 2) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
