"""Servo dynamics (second-order closed form, limits, first-order option), flapping steady state, speed flapping."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from heliid.model import HelicopterParams, linearize, rhs, trim
from heliid.model.states import STATE_NAMES

PAR = HelicopterParams.paper()
I = {n: i for i, n in enumerate(STATE_NAMES)}


def _servo_run(par, cmd, t_end=0.3, channel=0):
    pv = par.to_vector()
    x0 = np.zeros(23)
    x0[2] = -1000.0
    u = np.zeros(4)
    u[channel] = cmd
    xdot = np.empty(23)

    def f(t, x):
        rhs(x, u, np.zeros(3), pv, xdot)
        return xdot.copy()
    return solve_ivp(f, (0, t_end), x0, method="RK45", rtol=1e-10, atol=1e-12, dense_output=True, max_step=1e-3)


def test_second_order_servo_step_matches_closed_form():
    par = PAR.replace(servo_lat_rate_max=100.0)
    sol = _servo_run(par, 0.05)
    wn, z = par.servo_wn, par.servo_zeta
    wd = wn * math.sqrt(1 - z * z)
    for t in np.linspace(0.01, 0.3, 12):
        ref = 0.05 * (1 - math.exp(-z * wn * t) * (math.cos(wd * t) + z / math.sqrt(1 - z * z) * math.sin(wd * t)))
        assert sol.sol(t)[I["servo_lat"]] == pytest.approx(ref, abs=1e-8)


def test_rate_limit_and_end_stops():
    par = PAR.replace(servo_lat_rate_max=0.5)
    sol = _servo_run(par, 1.0, t_end=1.0)          # command beyond the 0.26 rad end stop
    pos = sol.sol(np.linspace(0, 1.0, 2001))[I["servo_lat"]]
    slope = np.diff(pos) / (1.0 / 2000)
    assert slope.max() <= 0.5 + 1e-6                # never faster than the rate limit
    assert slope.max() > 0.49                       # and it does reach it (slewing)
    # the end stop is a switch in the rhs: an adaptive integrator may cross it within one step (~1e-9 rad);
    # the linkages always see the clipped position
    assert pos.max() <= par.servo_lat_max + 1e-6 and pos[-1] == pytest.approx(par.servo_lat_max, abs=1e-6)


def test_first_order_servo_option():
    par = PAR.replace(servo_order=1, servo_lat_rate_max=100.0)
    sol = _servo_run(par, 0.05)
    for t in (0.01, 0.05, 0.1):
        assert sol.sol(t)[I["servo_lat"]] == pytest.approx(0.05 * (1 - math.exp(-par.servo_wn * t)), abs=1e-8)


def test_flapping_steady_state_follows_cyclic():
    # eq. 13 at p = q = 0, no airspeed: a_s = theta_a + A_b b_s, b_s = theta_b - A_b a_s  (A_b dimensionless)
    tp = trim(PAR)
    A_b = 8 * PAR.k_beta / (PAR.lock_number * PAR.omega_mr**2 * PAR.I_beta)
    a_s, b_s = tp.state("a_s"), tp.state("b_s")
    th_a, th_b = PAR.k_lon * tp.u[1], PAR.k_lat * tp.u[0]
    assert a_s == pytest.approx(th_a + A_b * b_s, abs=1e-12)
    assert b_s == pytest.approx(th_b - A_b * a_s, abs=1e-12)


def test_speed_flapping_switch_drives_gust_response():
    tp = trim(PAR)
    on = linearize(PAR, tp)
    off_par = PAR.replace(speed_flapping=False)
    off = linearize(off_par, trim(off_par))
    # pitch response to a head-on gust comes through blow-back (ERRATA row 13): zero without it
    assert on.entry("E", "a_s", "u_wind") == pytest.approx(-PAR.da_dmu / (PAR.omega_mr * PAR.R_mr) /
                                                            (16 / (PAR.lock_number * PAR.omega_mr)), rel=1e-6)
    assert off.entry("E", "a_s", "u_wind") == 0.0 and off.entry("E", "b_s", "v_wind") == 0.0
    assert abs(on.entry("E", "b_s", "v_wind")) > 0
