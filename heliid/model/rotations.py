"""Rotation matrix (eq. 2, corrected) and Euler-rate matrix (eq. 4, corrected), 3-2-1 Euler angles.

``R_nb = Rz(psi) Ry(theta) Rx(phi)`` maps body axes to NED (eq. 1: ``pos_dot_ned = R_nb [u v w]``);
``[phi_dot, theta_dot, psi_dot] = W(phi, theta) [p q r]`` (eq. 3). The numpy versions are for users and
tests; the ``*_nb`` scalar versions are what the compiled right-hand side calls.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["rotation_nb", "euler_rate_matrix", "rotation_nb_into", "euler_rates"]


def rotation_nb(phi: float, theta: float, psi: float) -> np.ndarray:
    """Body-to-NED rotation matrix (3x3) for 3-2-1 Euler angles in rad (eq. 2 as ERRATA corrects it)."""
    out = np.empty((3, 3))
    rotation_nb_into(phi, theta, psi, out)
    return out


def euler_rate_matrix(phi: float, theta: float) -> np.ndarray:
    """W with [phi_dot, theta_dot, psi_dot] = W [p, q, r] (eq. 4 as ERRATA corrects it); singular at theta = +-pi/2."""
    sp, cp, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    return np.array([[1.0, sp * tt, cp * tt], [0.0, cp, -sp], [0.0, sp / ct, cp / ct]])


@njit(cache=True)
def rotation_nb_into(phi, theta, psi, out):  # pragma: no cover - compiled
    """Write R_nb (eq. 2, corrected) into the 3x3 array ``out``."""
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    ss, cs = math.sin(psi), math.cos(psi)
    out[0, 0] = ct * cs                       # eq. 2
    out[0, 1] = sf * st * cs - cf * ss
    out[0, 2] = cf * st * cs + sf * ss
    out[1, 0] = ct * ss
    out[1, 1] = sf * st * ss + cf * cs
    out[1, 2] = cf * st * ss - sf * cs
    out[2, 0] = -st
    out[2, 1] = sf * ct
    out[2, 2] = cf * ct


@njit(cache=True)
def euler_rates(phi, theta, p, q, r):  # pragma: no cover - compiled
    """(phi_dot, theta_dot, psi_dot) from body rates (eqs. 3-4, corrected)."""
    sf, cf = math.sin(phi), math.cos(phi)
    ct = math.cos(theta)
    tt = math.sin(theta) / ct
    return (p + (sf * q + cf * r) * tt,     # eq. 4
            cf * q - sf * r,
            (sf * q + cf * r) / ct)
