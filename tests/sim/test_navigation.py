"""The onboard navigation filter (heliid.sim.navigation: GPS + accelerometers, per NED axis), flown by
heliid's flight controllers and, by default, by the baseline stabilizer (``navigation_filter=False``: raw GPS).

Oracles: the Kalman gain against the Riccati recursion iterated to convergence; closed-form trajectories fed
to the stabilizer's compiled step; the still-air hover, where GPS noise fed back raw used to shake the
helicopter."""

from __future__ import annotations

import math

import numpy as np

from heliid.model import HelicopterParams, trim
from heliid.sim import BaselineStabilizer, manoeuvres, simulate
from heliid.sim.navigation import (
    DEFAULT_NAVIGATION,
    NAV_GAIN_SIZE,
    navigation_gain,
    navigation_gains,
    navigation_update,
)
from heliid.sim.stabilizer import S_NAV, lqr_step

PAPER = HelicopterParams.paper()


def test_gain_is_the_limit_of_the_kalman_recursion():
    cfg = {**DEFAULT_NAVIGATION, "gps_rate_hz": 5.0, "accel_psd_m_s2": 0.2}
    T = 0.2
    Phi = np.array([[1.0, T], [0.0, 1.0]])
    Q = 0.2**2 * np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]])
    R = np.diag([0.05**2, 0.05**2])
    P = np.eye(2)
    for _ in range(2000):  # predicted covariance -> update -> predict
        K = P @ np.linalg.inv(P + R)
        P = Phi @ ((np.eye(2) - K) @ P) @ Phi.T + Q
    np.testing.assert_allclose(navigation_gain(cfg), P @ np.linalg.inv(P + R), rtol=1e-10)


def _run_filter(t, pos, vel, acc, gps_hz=10.0, gps_noise=0.0, seed=0):
    """Drive lqr_step at 200 Hz with level attitude: GPS (pos, vel) held at gps_hz, accelerometers every tick.

    acc is the NED kinematic acceleration; the accelerometers measure f = acc - g e_d."""
    stab = BaselineStabilizer(PAPER, trim(PAPER, height=5.0), navigation_filter=True)
    state, prm = stab.initial_state(None), stab.params_vector()
    u, meas = np.zeros(4), np.zeros(16)
    rng = np.random.default_rng(seed)
    est = np.zeros((len(t), 6))
    every = int(round(200.0 / gps_hz))
    for k in range(len(t)):
        if k % every == 0:
            meas[0:3] = pos[k] + gps_noise * rng.standard_normal(3)
            meas[3:6] = vel[k] + gps_noise * rng.standard_normal(3)
        meas[12:15] = acc[k] - np.array([0.0, 0.0, PAPER.g])
        lqr_step(t[k], meas, np.zeros(10), state, prm, u)
        est[k] = state[S_NAV:S_NAV + 6]
    return est


def test_filter_follows_a_fast_trajectory_between_gps_fixes():
    # 2 Hz vertical oscillation of 5 cm: the 10 Hz GPS with sample-and-hold is up to a w 0.1 s late
    t = np.arange(0, 20.0, 0.005)
    w, a = 2 * math.pi * 2.0, 0.05
    pos = np.column_stack([0.1 * t, 0 * t, -5.0 + a * np.sin(w * t)])
    vel = np.column_stack([0.1 + 0 * t, 0 * t, a * w * np.cos(w * t)])
    acc = np.column_stack([0 * t, 0 * t, -a * w * w * np.sin(w * t)])
    est = _run_filter(t, pos, vel, acc)
    late = t > 10.0
    held = vel[(np.arange(len(t)) // 20) * 20]
    err_held = np.max(np.abs(held[late, 2] - vel[late, 2]))
    err_est = np.max(np.abs(est[late, 5] - vel[late, 2]))
    assert err_held > 0.05
    assert err_est < 0.1 * err_held, (err_est, err_held)
    assert np.max(np.abs(est[late, :3] - pos[late])) < 1e-3


def test_filter_error_matches_its_closed_form_covariance_under_gps_noise():
    """Exact accelerometers, noisy GPS: after each update the error obeys e+ = (I - K) Phi e + K n, whose
    steady covariance solves a discrete Lyapunov equation (scipy); the measured spread must match it."""
    from scipy.linalg import solve_discrete_lyapunov

    t = np.arange(0, 120.0, 0.005)
    pos = np.tile([1.0, -2.0, -5.0], (len(t), 1))
    zero = np.zeros((len(t), 3))
    est = _run_filter(t, pos, zero, zero, gps_noise=0.05, seed=3)
    K = navigation_gain(DEFAULT_NAVIGATION)
    Phi = np.array([[1.0, 0.1], [0.0, 1.0]])
    Acl = (np.eye(2) - K) @ Phi
    sigma = solve_discrete_lyapunov(Acl, K @ np.diag([0.05**2, 0.05**2]) @ K.T)
    after = np.arange(len(t))[(np.arange(len(t)) % 20 == 0) & (t > 5.0)]  # just after a GPS update
    err_p = (est[after, :3] - pos[after]).ravel()
    err_v = est[after, 3:6].ravel()
    np.testing.assert_allclose([np.std(err_p), np.std(err_v)], np.sqrt(np.diag(sigma)), rtol=0.1)
    # ... and the filter does average: both below the GPS's own noise
    assert np.all(np.sqrt(np.diag(sigma)) < 0.05)


def test_the_default_stabilizer_flies_the_filter():
    assert BaselineStabilizer(PAPER).navigation_filter
    assert not BaselineStabilizer(PAPER, navigation_filter=False).navigation_filter
    r = simulate(PAPER, manoeuvres.hover(1.0), seed=0)  # simulate's default controller
    assert r.meta["controller"]["navigation"]["filter"] is True


def test_still_air_hover_does_not_shake_on_gps_noise():
    """Default sensors (5 cm / 5 cm/s GPS at 10 Hz, 50 ms late). Fed back raw, the GPS noise shakes the
    stabilizer's height loop at 1.6 Hz (az 3.35 m/s^2, w 0.30 m/s rms in still air); on the navigation filter
    the hover is quiet (0.52 and 0.056)."""
    def spread(nav):
        r = simulate(PAPER, manoeuvres.hover(30.0), seed=1, controller=BaselineStabilizer(PAPER, navigation_filter=nav))
        assert r.failure is None
        tr = r.tables["truth"]
        late = tr["time"].to_numpy() > 10.0
        return (np.std(tr["az"].to_numpy()[late]), np.std(tr["w"].to_numpy()[late]),
                np.max(np.abs(tr["height"].to_numpy()[late] - 5.0)))

    az_f, w_f, dh_f = spread(True)
    az_r, w_r, _ = spread(False)
    assert az_f < 1.0 and w_f < 0.1 and dh_f < 0.1
    assert az_r > 3 * az_f and w_r > 3 * w_f


def test_each_axis_is_corrected_with_its_own_gain():
    """Per-axis gains (north, east, down): one GPS update of a known innovation moves each axis's position and
    velocity by exactly its own 2x2 gain times that innovation; a scalar psd gives three equal gains."""
    cfg = {**DEFAULT_NAVIGATION, "accel_psd_m_s2": [0.3, 0.1, 0.03]}
    L = navigation_gains(cfg)
    assert L.shape == (3, 2, 2) and L.size == NAV_GAIN_SIZE
    for i, q in enumerate((0.3, 0.1, 0.03)):
        np.testing.assert_allclose(L[i], navigation_gain({**DEFAULT_NAVIGATION, "accel_psd_m_s2": q}), rtol=1e-12)
    assert L[2, 1, 1] < 0.5 * L[0, 1, 1]  # a smaller prediction error trusts the GPS velocity less
    one = navigation_gain(DEFAULT_NAVIGATION)
    np.testing.assert_array_equal(navigation_gains(DEFAULT_NAVIGATION), np.stack([one] * 3))
    prm = np.concatenate([[0.0], L.ravel()])
    state = np.zeros(13)
    meas = np.zeros(16)
    meas[12:15] = [0.0, 0.0, -9.81]  # level, at rest: the prediction stays put
    navigation_update(meas, state, 0, prm, 1, 0.005, 9.81)  # starts at the fix (0)
    dp, dv = np.array([0.1, -0.2, 0.3]), np.array([0.05, 0.02, -0.04])
    meas[0:3], meas[3:6] = dp, dv  # a new GPS sample
    navigation_update(meas, state, 0, prm, 1, 0.005, 9.81)
    for i in range(3):
        want = L[i] @ np.array([dp[i], dv[i]])
        np.testing.assert_allclose([state[i], state[3 + i]], want, rtol=1e-9, atol=1e-15)
