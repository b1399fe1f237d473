"""A toy plant with the model's rhs signature and 23-state layout, for testing the loop independently of it.

Rigid body with gravity, thrust k_T * servo_col along -z body, moments k_M * servo_{lat,lon,ped}, first-order
servos (rate 1/tau); flapping and yaw-integrator states stay zero. pvec = [g, mass, k_T, k_M, tau, drag].
"""

import math

import numpy as np
from numba import njit


@njit(cache=True)
def toy_rhs(x, u, wind_ned, pvec, xdot):
    g, m, kT, kM, tau, drag = pvec[0], pvec[1], pvec[2], pvec[3], pvec[4], pvec[5]
    uu, vv, ww = x[3], x[4], x[5]
    phi, th, psi = x[6], x[7], x[8]
    p, q, r = x[9], x[10], x[11]
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    xdot[0] = ct * cp * uu + (sf * st * cp - cf * sp) * vv + (cf * st * cp + sf * sp) * ww
    xdot[1] = ct * sp * uu + (sf * st * sp + cf * cp) * vv + (cf * st * sp - sf * cp) * ww
    xdot[2] = -st * uu + sf * ct * vv + cf * ct * ww
    T = kT * x[18]
    xdot[3] = -(q * ww - r * vv) - g * st - drag * (uu - wind_ned[0])
    xdot[4] = -(r * uu - p * ww) + g * sf * ct - drag * (vv - wind_ned[1])
    xdot[5] = -(p * vv - q * uu) + g * cf * ct - T / m - drag * (ww - wind_ned[2])
    xdot[6] = p + (sf * q + cf * r) * st / ct
    xdot[7] = cf * q - sf * r
    xdot[8] = (sf * q + cf * r) / ct
    xdot[9] = kM * x[15]
    xdot[10] = kM * x[16]
    xdot[11] = kM * x[17]
    for i in range(12, 15):
        xdot[i] = 0.0
    for i in range(4):
        xdot[15 + i] = (u[i] - x[15 + i]) / tau
    for i in range(19, 23):
        xdot[i] = 0.0


TOY_PVEC = np.array([9.81, 7.6, 100.0, 2.0, 0.05, 0.0])
