"""Trim: residual, ERRATA's sanity ranges (with the known miss on tail thrust), flight envelope, errors."""

import math

import numpy as np
import pytest

from heliid.errors import TrimError
from heliid.model import HelicopterParams, rhs, trim

PAR = HelicopterParams.paper()


@pytest.fixture(scope="module")
def hover():
    return trim(PAR)


def test_hover_residual_and_full_rhs(hover):
    assert hover.residual < 1e-9
    xdot = np.empty(23)
    rhs(hover.x, hover.u, np.zeros(3), PAR.to_vector(), xdot)
    assert np.max(np.abs(xdot)) < 1e-9     # hover: positions are steady too


def test_hover_momentum_balance(hover):
    # independent oracle: body-z force balance T cos(b_s) = m g cos(phi) + downwash drag, and momentum theory
    T, vi = hover.thrust, hover.v_induced
    phi = hover.state("phi")
    downwash = 0.5 * PAR.rho * PAR.S_fz * vi**2
    assert abs(T * math.cos(hover.state("b_s")) - PAR.mass * PAR.g * math.cos(phi) - downwash) < 1e-8
    assert abs(vi - math.sqrt(T / (2 * PAR.rho * math.pi * PAR.R_mr**2))) < 1e-5
    # torque = power / Omega; tail thrust balances it (N_tr = T_tr l_tr)
    assert abs(hover.tail_thrust * PAR.l_tr - hover.torque) < 1e-9


def test_errata_sanity_ranges(hover):
    s = hover.summary()
    assert 3.5 < s["collective_pitch_deg"] < 4.5           # "about 4 deg"
    assert 3.6 < s["v_induced_m_s"] < 4.0                  # "about 3.8 m/s"
    assert 5.0 <= s["torque_N_m"] <= 8.0
    assert 1.0 < s["phi_deg"] < 6.0                        # "a few degrees right"


def test_tail_thrust_sanity_range_is_missed_by_known_amount(hover):
    # ERRATA expects 6-10 N; with its own parameters torque/l_tr = 5.52/0.96 = 5.75 N (docs/model.md).
    # This test pins the honest value so a change is noticed: it is torque / l_tr, not a fitted number.
    assert hover.tail_thrust == pytest.approx(hover.torque / PAR.l_tr, rel=1e-9)
    assert 5.5 < hover.tail_thrust < 6.0


@pytest.mark.parametrize("kw", [dict(speed_n=10.0), dict(speed_e=10.0), dict(speed_n=-5.0, speed_e=5.0),
                                dict(climb_rate=2.0), dict(climb_rate=-1.0), dict(height=0.65),
                                dict(speed_n=3.0, wind_ned=(2.0, -1.0, 0.0), psi=1.2)])
def test_flight_envelope(kw):
    tp = trim(PAR, **kw)
    assert tp.residual < 1e-9
    xdot = np.empty(23)
    rhs(tp.x, tp.u, np.asarray(kw.get("wind_ned", (0, 0, 0)), float), PAR.to_vector(), xdot)
    vel = np.array([kw.get("speed_n", 0.0), kw.get("speed_e", 0.0), -kw.get("climb_rate", 0.0)])
    np.testing.assert_allclose(xdot[:3], vel, atol=1e-12)    # flies the requested ground velocity
    assert np.max(np.abs(xdot[3:])) < 1e-9


def test_ground_effect_lowers_collective_and_power(hover):
    low = trim(PAR, height=0.65)
    assert low.collective_pitch_rad < hover.collective_pitch_rad
    assert low.torque < hover.torque
    assert low.outputs["k_ground"] < 0.95


def test_wind_equals_airspeed():
    # hovering in a 4 m/s north wind is aerodynamically the same as flying 4 m/s south in still air
    a = trim(PAR, wind_ned=(4.0, 0.0, 0.0))
    b = trim(PAR, speed_n=-4.0)
    np.testing.assert_allclose(a.x[6:], b.x[6:], atol=1e-9)
    np.testing.assert_allclose(a.u, b.u, atol=1e-9)


def test_no_trim_beyond_limits():
    with pytest.raises(TrimError, match="collective servo .* outside its limits .*thrust"):
        trim(PAR.replace(mass=40.0, servo_ped_max=2.0))
    with pytest.raises(TrimError, match="skid height"):
        trim(PAR, height=0.1)
    with pytest.raises(TrimError):
        trim(PAR, speed_n=60.0)


def test_trim_grid_both_rotor_senses():
    # 540 conditions: ground speeds to 10 m/s in every direction, climb/descent, in and out of ground effect,
    # two headings, both rotor senses: every one trims to 1e-9 and flies the requested ground velocity
    import itertools

    xdot = np.empty(23)
    for sense in (1, -1):
        par = PAR.replace(rotor_sense=sense)
        pv = par.to_vector()
        for sn, se, cr, h, psi in itertools.product((-10, -5, 0, 5, 10), (-10, 0, 10), (-1, 0, 2),
                                                    (None, 0.65, 3.0), (0.0, 4.77)):
            tp = trim(par, speed_n=sn, speed_e=se, climb_rate=cr, height=h, psi=psi)
            rhs(tp.x, tp.u, np.zeros(3), pv, xdot)
            assert tp.residual < 1e-9
            np.testing.assert_allclose(xdot[:3], [sn, se, -cr], atol=1e-9)
