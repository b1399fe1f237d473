"""Physics against closed forms and invariants: free fall, zero thrust, torque-free rotation, mirror symmetry,
ground contact (rest, take-off, landing). Integration by scipy's DOP853 or a small RK4 (independent of heliid.sim).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from heliid.model import HelicopterParams, outputs, rest_on_ground, rhs, rotation_nb, trim
from heliid.model.states import N_OUTPUTS, STATE_NAMES, Y_AX, Y_AZ, Y_GROUND_FORCE, Y_THRUST

PAR = HelicopterParams.paper()
I = {n: i for i, n in enumerate(STATE_NAMES)}


def _f(pv, u, wind=np.zeros(3)):
    xdot = np.empty(23)

    def f(t, x):
        rhs(x, u, wind, pv, xdot)
        return xdot.copy()
    return f


def _rk4(pv, x, u, dt, n, wind=np.zeros(3)):
    f = _f(pv, u, wind)
    out = [x.copy()]
    for _ in range(n):
        k1 = f(0, x)
        k2 = f(0, x + 0.5 * dt * k1)
        k3 = f(0, x + 0.5 * dt * k2)
        k4 = f(0, x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x.copy())
    return np.array(out)


def test_vacuum_free_fall_and_torque_free_rotation():
    # "thrust off": no air (rho -> 0) and no hub spring: a rigid body in a uniform gravity field
    par = PAR.replace(rho=1e-12, k_beta=0.0, Jxz=0.02)
    pv = par.to_vector()
    x0 = np.zeros(23)
    x0[I["pos_d"]] = -500.0
    x0[I["u"]], x0[I["v"]], x0[I["w"]] = 3.0, -1.0, 2.0
    x0[I["phi"]], x0[I["theta"]], x0[I["psi"]] = 0.2, -0.3, 1.0
    x0[I["p"]], x0[I["q"]], x0[I["r"]] = 0.7, -0.4, 1.1
    t_end = 3.0
    sol = solve_ivp(_f(pv, np.zeros(4)), (0, t_end), x0, method="DOP853", rtol=1e-11, atol=1e-11,
                    dense_output=True)
    v0_ned = rotation_nb(*x0[6:9]) @ x0[3:6]
    J = np.array([[par.Jx, 0, -par.Jxz], [0, par.Jy, 0], [-par.Jxz, 0, par.Jz]])
    h0 = rotation_nb(*x0[6:9]) @ J @ x0[9:12]
    e0 = 0.5 * x0[9:12] @ J @ x0[9:12]
    for t in np.linspace(0.2, t_end, 8):
        x = sol.sol(t)
        R = rotation_nb(*x[6:9])
        expected = x0[0:3] + v0_ned * t + np.array([0, 0, 0.5 * par.g * t * t])      # closed-form parabola
        np.testing.assert_allclose(x[0:3], expected, atol=1e-7)
        np.testing.assert_allclose(R @ x[3:6], v0_ned + [0, 0, par.g * t], atol=1e-7)
        np.testing.assert_allclose(R @ J @ x[9:12], h0, atol=1e-8)                    # angular momentum (NED)
        assert abs(0.5 * x[9:12] @ J @ x[9:12] - e0) < 1e-8                          # rotational energy


def test_zero_thrust_fall_with_fuselage_drag_closed_form():
    # zero lift slope: no rotor thrust at all; only the fuselage's vertical drag (eq. 11) acts:
    # w' = g - rho S_z w^2 / (2 m)  ->  w = v_t tanh(g t / v_t), pos_d = (v_t^2 / g) ln cosh(g t / v_t)
    par = PAR.replace(a_mr=1e-15, a_tr=1e-15, cd0_mr=0.0)
    pv = par.to_vector()
    x0 = np.zeros(23)
    x0[I["pos_d"]] = -1000.0
    out = np.empty(N_OUTPUTS)
    outputs(x0, np.zeros(4), np.zeros(3), pv, out)
    assert abs(out[Y_THRUST]) < 1e-12 and abs(out[Y_AZ]) < 1e-12      # accelerometer reads 0 g in free fall
    # (up to 2.5 s: the fuselage-drag power then spins the helicopter up in yaw, which is not part of the oracle)
    sol = solve_ivp(_f(pv, np.zeros(4)), (0, 2.5), x0, method="DOP853", rtol=1e-11, atol=1e-11, dense_output=True)
    vt = math.sqrt(2 * par.mass * par.g / (par.rho * par.S_fz))
    for t in (0.5, 1.0, 2.0, 2.5):
        x = sol.sol(t)
        assert x[I["w"]] == pytest.approx(vt * math.tanh(par.g * t / vt), rel=1e-8)
        assert x[I["pos_d"]] + 1000.0 == pytest.approx(vt**2 / par.g * math.log(math.cosh(par.g * t / vt)), rel=1e-8)
        assert abs(x[I["u"]]) < 1e-9 and abs(x[I["v"]]) < 1e-9


MIRROR = [I[n] for n in ("pos_e", "v", "phi", "psi", "p", "r", "b_s", "yaw_int", "servo_lat", "servo_ped",
                         "servo_lat_rate", "servo_ped_rate")]


def _mirror(x, u=None, w=None):
    x = x.copy()
    x[MIRROR] *= -1
    if u is not None:
        u = u.copy()
        u[[0, 2]] *= -1
        w = w * np.array([1, -1, 1])
        return x, u, w
    return x


@pytest.mark.parametrize("seed", range(5))
def test_mirror_symmetry_with_rotor_sense_flipped(seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(scale=[1, 1, 0.1, 3, 3, 1, .2, .2, 3, .5, .5, .5, .02, .02, .1, .05, .05, .05, .01,
                          .3, .3, .3, .1])
    x[I["pos_d"]] -= 0.5 if seed % 2 else 5.0        # some cases in ground effect, one with skids touching
    if seed == 4:
        x[I["pos_d"]] = -0.15
    u = rng.normal(scale=0.02, size=4)
    w = rng.normal(scale=2.0, size=3)
    a, b = np.empty(23), np.empty(23)
    rhs(x, u, w, PAR.to_vector(), a)
    xm, um, wm = _mirror(x, u, w)
    rhs(xm, um, wm, PAR.replace(rotor_sense=-1).to_vector(), b)
    np.testing.assert_allclose(b, _mirror(a), rtol=1e-10, atol=1e-10)
    assert np.max(np.abs(a[MIRROR])) > 1e-3          # the test is not trivially satisfied


def test_counter_clockwise_rotor_trims_to_the_mirror_image():
    right, left = trim(PAR), trim(PAR.replace(rotor_sense=-1))
    np.testing.assert_allclose(left.x, _mirror(right.x), atol=1e-9)
    assert right.state("phi") > 0 > left.state("phi")
    assert left.tail_thrust == pytest.approx(right.tail_thrust, rel=1e-9)


def test_rest_on_ground_is_an_equilibrium():
    par = PAR.replace(cd0_mr=0.0)                    # no rotor torque at flat pitch: nothing to hold
    x, u = rest_on_ground(par, psi=0.4, pos_n=2.0)
    xdot = np.empty(23)
    rhs(x, u, np.zeros(3), par.to_vector(), xdot)
    assert np.max(np.abs(xdot)) < 1e-12
    out = np.empty(N_OUTPUTS)
    outputs(x, u, np.zeros(3), par.to_vector(), out)
    assert out[Y_GROUND_FORCE] == pytest.approx(par.mass * par.g, rel=1e-12)
    assert out[Y_AZ] == pytest.approx(-par.g, rel=1e-12) and abs(out[Y_AX]) < 1e-12   # accelerometer: 1 g up
    # and it stays there: 1 s of RK4 at 1 kHz from a state dropped 2 cm
    x[I["pos_d"]] -= 0.02
    traj = _rk4(par.to_vector(), x, u, 1e-3, 1500)
    np.testing.assert_allclose(traj[-1, 2], -(par.skid_height - par.mass * par.g / (4 * par.skid_k)), atol=1e-5)
    assert np.max(np.abs(traj[-1, 3:6])) < 1e-4 and np.max(np.abs(traj[-1, 9:12])) < 1e-4
    np.testing.assert_allclose(traj[-1, 6:8], [0.0, 0.0], atol=1e-6)
    # heading: the 2 cm drop makes the rotor produce thrust (w_r = w), hence torque, for a moment
    assert abs(traj[-1, 8] - 0.4) < 1e-4


def test_rest_with_rotor_torque_creeps_only_slowly():
    # real profile drag, tail rotor set to cancel the torque: its side force is held by regularised
    # friction, which creeps (no true stiction without extra states); measured 2.2 mm/s, bound 5 mm/s
    x, u = rest_on_ground(PAR)
    xdot = np.empty(23)
    rhs(x, u, np.zeros(3), PAR.to_vector(), xdot)
    assert abs(xdot[I["r"]]) < 1e-9                     # torque balanced by the tail rotor
    traj = _rk4(PAR.to_vector(), x, u, 1e-3, 2000)
    assert abs(traj[-1, I["psi"]]) < math.radians(0.01)
    speed = np.hypot(*(traj[-1, :2] - traj[1000, :2])) / 1.0
    assert speed < 0.005
    assert abs(traj[-1, 2] - x[2]) < 1e-4


def test_take_off_and_landing_from_the_ground():
    x, u = rest_on_ground(PAR)
    hover = trim(PAR, height=0.65)
    u_up = hover.u.copy()
    u_up[3] *= 1.15                                     # a bit more collective than hover in ground effect
    x[15:19] = hover.x[15:19] * [1, 1, 0, 0]            # cyclic at trim, collective servo starts at 0
    x[14] = hover.x[14]                                  # gyro integrator at its hover value
    traj = _rk4(PAR.to_vector(), x, u_up, 1e-3, 1000)
    height = -traj[:, 2]
    assert height[-1] > PAR.skid_height + 0.3            # it left the skids and climbs
    out = np.empty(N_OUTPUTS)
    outputs(traj[-1], u_up, np.zeros(3), PAR.to_vector(), out)
    assert out[Y_GROUND_FORCE] == 0.0
    # landing: low collective from 0.6 m, settles on the skids without going through the ground
    x2 = hover.x.copy()
    x2[2] = -0.6
    u_dn = hover.u.copy()
    u_dn[3] *= 0.8
    traj = _rk4(PAR.to_vector(), x2, u_dn, 1e-3, 3000)
    assert -traj[:, 2].min() > PAR.skid_height - 0.05
    assert abs(traj[-1, I["w"]]) < 0.05 and -traj[-1, 2] < PAR.skid_height


def test_skid_contact_is_passive():
    # no air: drop the helicopter tilted and sliding onto the ground; kinetic + potential + spring energy
    # may only decrease (damping and friction dissipate), and it ends at rest on its skids
    par = PAR.replace(rho=1e-12, k_beta=0.0)
    pv = par.to_vector()
    x = np.zeros(23)
    x[I["pos_d"]] = -0.35
    x[I["u"]], x[I["v"]], x[I["phi"]], x[I["theta"]], x[I["r"]] = 0.5, -0.3, 0.05, -0.04, 0.3
    J = np.diag([par.Jx, par.Jy, par.Jz])

    def energy(x):
        R = rotation_nb(*x[6:9])
        kinetic = 0.5 * par.mass * x[3:6] @ x[3:6] + 0.5 * x[9:12] @ J @ x[9:12]
        potential = par.mass * par.g * (-x[2])          # height = -pos_d
        spring = 0.0
        for rx in (par.skid_x, -par.skid_x):
            for ry in (par.skid_y, -par.skid_y):
                depth = x[2] + R[2] @ [rx, ry, par.skid_height]
                spring += 0.5 * par.skid_k * depth**2 if depth > 0 else 0.0
        return kinetic + potential + spring

    traj = _rk4(pv, x, np.zeros(4), 5e-4, 6000)
    e = np.array([energy(s) for s in traj])
    assert np.all(np.diff(e) < 1e-9)                   # never gains energy (measured max +7e-15 J per step)
    assert e[0] - e[-1] > par.mass * par.g * (0.35 - par.skid_height)   # the drop's energy was dissipated
    assert np.max(np.abs(traj[-1, 3:6])) < 0.02 and np.max(np.abs(traj[-1, 9:12])) < 0.05
