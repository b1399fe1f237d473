"""Onboard navigation: the GPS/accelerometer position-velocity filter of small autopilots (one home).

Flown by the simulator's :class:`~heliid.sim.stabilizer.BaselineStabilizer` (by default) and by heliid's own flight
controllers (:mod:`heliid.control.flight`): the paper's "GPS fused with integrated velocity". Per NED axis,
position and velocity are predicted every controller step with the accelerometers rotated to NED
(R_nb f_b + g e_d, eq. 2) and corrected on each new GPS sample with the steady-state Kalman gain of
:func:`navigation_gain`. Fed back raw instead, 10 Hz GPS noise and its sample-and-hold drive a height loop
into a heave shake (the baseline stabilizer did until it flew this filter by default: az 3.4 m/s^2 rms in
still air with the default sensors; ``BaselineStabilizer(navigation_filter=False)`` still does).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla
from numba import njit

__all__ = ["DEFAULT_NAVIGATION", "NAV_STATE_SIZE", "NAV_GAIN_SIZE", "navigation_gain", "navigation_gains",
           "navigation_update"]

#: the filter's design figures: GPS rate and noise (the simulator's default sensors) and the spectral
#: density of the accelerometer-based prediction's error (one value for every axis, or [north, east, down])
DEFAULT_NAVIGATION = {"gps_rate_hz": 10.0, "gps_pos_noise_m": 0.05, "gps_vel_noise_m_s": 0.05,
                      "accel_psd_m_s2": 0.3}
#: controller-state entries the filter uses from its offset: NED position, velocity (6), the last GPS
#: sample (6, to notice a new one), started flag (1)
NAV_STATE_SIZE = 13
#: parameter entries of the filter's gains: one 2x2 gain per NED axis, row-major, north, east, down
NAV_GAIN_SIZE = 12


def navigation_gain(cfg) -> np.ndarray:
    """Steady-state Kalman gain (2x2, row-major [[Lpp, Lpv], [Lvp, Lvv]]) of the per-axis position/velocity
    filter: prediction with the measured acceleration over one GPS period T, measurement [p, v]. ``cfg``'s
    ``accel_psd_m_s2`` is one number here (see :func:`navigation_gains` for one per axis)."""
    T = 1.0 / float(cfg["gps_rate_hz"])
    q = float(cfg["accel_psd_m_s2"]) ** 2  # acceleration error spectral density (m/s^2)^2 s
    Phi = np.array([[1.0, T], [0.0, 1.0]])
    Q = q * np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]])
    R = np.diag([float(cfg["gps_pos_noise_m"]) ** 2, float(cfg["gps_vel_noise_m_s"]) ** 2])
    Pp = sla.solve_discrete_are(Phi.T, np.eye(2), Q, R)
    return Pp @ np.linalg.inv(Pp + R)


def navigation_gains(cfg) -> np.ndarray:
    """The three axes' gains [north, east, down] (3 x 2 x 2) of :func:`navigation_gain`; ``accel_psd_m_s2``
    one number for all axes or three. Flattened, the filter's NAV_GAIN_SIZE parameter entries."""
    psd = np.broadcast_to(np.asarray(cfg["accel_psd_m_s2"], dtype=float), (3,))
    return np.stack([navigation_gain({**cfg, "accel_psd_m_s2": float(v)}) for v in psd])


@njit(cache=True)
def navigation_update(meas, state, s_nav, prm, p_gain, h, g):  # pragma: no cover - compiled
    """One step of the filter on ``state[s_nav : s_nav + NAV_STATE_SIZE]`` (layout: NAV_STATE_SIZE).

    meas : the simulator's measurement vector (GPS NED position 0-2 and velocity 3-5, attitude 6-8,
        accelerometers 12-14, m/s^2 specific force in body axes); prm[p_gain : p_gain + NAV_GAIN_SIZE] the
        gains of :func:`navigation_gains` (axis i at p_gain + 4 i); h the step (s); g gravity (m/s^2). The
        first call starts at the GPS fix.
    """
    s_gps, s_init = s_nav + 6, s_nav + 12
    if state[s_init] == 0.0:
        for j in range(6):
            state[s_nav + j] = meas[j]
            state[s_gps + j] = meas[j]
        state[s_init] = 1.0
    phi, th, psi = meas[6], meas[7], meas[8]
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
    fx, fy, fz = meas[12], meas[13], meas[14]
    a = (ct * cp * fx + (sf * st * cp - cf * sp) * fy + (cf * st * cp + sf * sp) * fz,  # eq. 2: R_nb f_b
         ct * sp * fx + (sf * st * sp + cf * cp) * fy + (cf * st * sp - sf * cp) * fz,
         -st * fx + sf * ct * fy + cf * ct * fz + g)
    for i in range(3):
        state[s_nav + i] += h * state[s_nav + 3 + i] + 0.5 * h * h * a[i]
        state[s_nav + 3 + i] += h * a[i]
    new = False
    for j in range(6):
        if meas[j] != state[s_gps + j]:
            new = True
    if new:
        for i in range(3):
            dp = meas[i] - state[s_nav + i]
            dv = meas[3 + i] - state[s_nav + 3 + i]
            k = p_gain + 4 * i
            state[s_nav + i] += prm[k] * dp + prm[k + 1] * dv
            state[s_nav + 3 + i] += prm[k + 2] * dp + prm[k + 3] * dv
        for j in range(6):
            state[s_gps + j] = meas[j]
