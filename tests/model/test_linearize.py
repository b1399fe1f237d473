"""Linearization: central differences vs Richardson extrapolation, hand-derived entries, reductions, modes."""

import math

import control
import numpy as np
import pytest

from heliid.model import HelicopterParams, LinearModel, linearize, trim

PAR = HelicopterParams.paper()
CONDITIONS = [dict(), dict(speed_n=5.0), dict(height=0.65), dict(speed_e=8.0, wind_ned=(1.0, 2.0, 0.3), psi=0.7)]


@pytest.fixture(scope="module")
def hover():
    tp = trim(PAR)
    return tp, linearize(PAR, tp)


@pytest.mark.parametrize("kw", CONDITIONS)
def test_central_matches_richardson(kw):
    tp = trim(PAR, **kw)
    a, b = linearize(PAR, tp), linearize(PAR, tp, method="richardson")
    for M in "ABE":
        x, y = getattr(a, M), getattr(b, M)
        assert np.max(np.abs(x - y) / (np.abs(y) + 1.0)) < 1e-6, M


def test_shapes_and_names(hover):
    _, lin = hover
    assert lin.A.shape == (23, 23) and lin.B.shape == (23, 4) and lin.E.shape == (23, 3)
    assert lin.disturbances == ["u_wind", "v_wind", "w_wind"]
    assert lin.inputs == ["delta_lat", "delta_lon", "delta_ped", "delta_col"]


def test_heave_damping_from_momentum_theory(hover):
    # Z_w by hand: T = K (w + c - k v), v (v - w) = T / (2 rho A) in hover; downwash drag on the fuselage
    tp, lin = hover
    vi, k = tp.v_induced, tp.outputs["k_ground"]
    vm = vi / k
    K = PAR.rho * PAR.omega_mr * PAR.R_mr**2 * PAR.a_mr * PAR.b_mr * PAR.c_mr / 4
    a = 2 * PAR.rho * math.pi * PAR.R_mr**2
    dv_dw = (K + a * vm) / (2 * a * vm + K * k)
    dT_dw = K * (1 - k * dv_dw)
    dZfus_dw = -PAR.rho * PAR.S_fz * vi * (1 - k * dv_dw)
    Z_w = (-math.cos(tp.state("b_s")) * dT_dw + dZfus_dw) / PAR.mass
    assert lin.entry("A", "w", "w") == pytest.approx(Z_w, rel=1e-6)
    assert -1.5 < Z_w < -0.5
    # body-axis wind enters as -V: E'[w, w_wind] = -Z_w
    assert lin.entry("E", "w", "w_wind") == pytest.approx(-Z_w, rel=1e-6)


def test_flapping_entries_by_hand(hover):
    tp, lin = hover
    tau = 48 * PAR.R_mr / (PAR.lock_number * PAR.omega_mr * (3 * PAR.R_mr - 8 * PAR.e_mr))   # eq. 14
    A_b = 8 * PAR.k_beta / (PAR.lock_number * PAR.omega_mr**2 * PAR.I_beta)                  # eq. 16
    e = lin.entry
    assert e("A", "a_s", "a_s") == pytest.approx(-1 / tau, rel=1e-7)
    assert e("A", "b_s", "b_s") == pytest.approx(-1 / tau, rel=1e-7)
    assert e("A", "a_s", "b_s") == pytest.approx(A_b / tau, rel=1e-7)
    assert e("A", "b_s", "a_s") == pytest.approx(-A_b / tau, rel=1e-7)
    assert e("A", "a_s", "q") == pytest.approx(-1.0, abs=1e-8)
    assert e("A", "b_s", "p") == pytest.approx(-1.0, abs=1e-8)
    assert e("A", "a_s", "servo_lon") == pytest.approx(PAR.k_lon / tau, rel=1e-7)
    assert e("A", "a_s", "u") == pytest.approx(PAR.da_dmu / (PAR.omega_mr * PAR.R_mr * tau), rel=1e-6)
    # eq. 9: M = (k_beta + T l_hg) sin a_s
    assert e("A", "q", "a_s") == pytest.approx((PAR.k_beta + tp.thrust * PAR.l_hg) / PAR.Jy, rel=1e-6)
    # gravity (eq. 5) and the gyro integrator (eq. 17)
    assert e("A", "u", "theta") == pytest.approx(-PAR.g, rel=1e-7)
    assert e("A", "yaw_int", "r") == pytest.approx(-PAR.gyro_ki, rel=1e-7)
    assert e("B", "yaw_int", "delta_ped") == pytest.approx(PAR.gyro_ki * PAR.gyro_Ka, rel=1e-7)


def test_paper9_reduction_is_exact_at_dc(hover):
    _, lin = hover
    r9 = lin.reduce("paper9")
    assert r9.states == ["phi", "theta", "p", "q", "a_s", "b_s", "r", "yaw_int", "psi"]
    assert r9.A.shape == (9, 9) and r9.B.shape == (9, 4) and r9.E.shape == (9, 3)
    # residualized servos pass the command straight through: d(a_s_dot)/d(delta_lon) = k_lon / tau
    tau = 48 * PAR.R_mr / (PAR.lock_number * PAR.omega_mr * 3 * PAR.R_mr)
    assert r9.entry("B", "a_s", "delta_lon") == pytest.approx(PAR.k_lon / tau, rel=1e-7)
    # the flapping / body-coupled modes survive the reduction (oracle: eigenvalues of the full model). The
    # yaw pole does not: the tail servo sits inside the gyro loop, so residualizing it moves that pole
    # (documented in docs/model.md).
    full = np.linalg.eigvals(lin.A)
    body = [m for m in r9.eigen() if m["mode"].startswith(("flapping", "longitudinal body", "lateral body"))]
    assert len(body) == 2
    for m in body:
        lam = m["eigenvalue"]
        assert np.min(np.abs(full - lam)) < 0.01 * abs(lam)


def test_hover_reduction_and_statespace(hover):
    _, lin = hover
    h = lin.reduce("hover")
    assert h.states[:3] == ["u", "v", "w"] and len(h.states) == 12
    sys = h.to_statespace(with_disturbance=True)
    assert isinstance(sys, control.StateSpace)
    assert sys.input_labels == ["delta_lat", "delta_lon", "delta_ped", "delta_col", "u_wind", "v_wind", "w_wind"]
    assert sys.state_labels == h.states and sys.output_labels == h.outputs
    np.testing.assert_allclose(sys.A, h.A)


def test_to_model_roundtrip(tmp_path, hover):
    from heliid.ident.model_file import load_model

    _, lin = hover
    m = lin.reduce("paper9").to_model()
    assert m.source == "physical" and m.E_source == "physical" and m.structure == "paper9"
    m.save(tmp_path / "MODEL.json")
    back = load_model(tmp_path / "MODEL.json")
    np.testing.assert_allclose(back.A, m.A)
    np.testing.assert_allclose(back.E, m.E)
    assert back.trim["u"]["delta_col"] == pytest.approx(lin.trim.u[3])


def test_hover_modes_classified(hover):
    _, lin = hover
    modes = lin.eigen()
    names = [m["mode"] for m in modes]
    assert sum(n == "servo" for n in names) == 4
    assert "heave" in names and any(n.startswith("yaw") for n in names)
    assert any(n.startswith("flapping") for n in names)
    assert sum("integrator" in n for n in names) == 4          # pos_n, pos_e, pos_d (no height stiffness OGE), psi
    heave = next(m for m in modes if m["mode"] == "heave")
    assert heave["eigenvalue"].real == pytest.approx(lin.entry("A", "w", "w"), rel=0.05)
    # servo poles: omega_n 38 rad/s, zeta 0.5 (ERRATA) for the three servos outside the gyro loop
    servo = [m for m in modes if m["mode"] == "servo" and "servo_ped" not in m["dominant"]]
    for m in servo:
        assert m["wn_rad_s"] == pytest.approx(38.0, rel=1e-6) and m["zeta"] == pytest.approx(0.5, rel=1e-6)


def test_unknown_reduction(hover):
    with pytest.raises(ValueError):
        hover[1].reduce("nope")
    assert isinstance(hover[1], LinearModel)


@pytest.mark.parametrize("kw", [dict(), dict(speed_n=6.0, psi=0.8), dict(speed_e=4.0, wind_ned=(1.0, -2.0, 0.0))])
def test_wind_jacobian_is_minus_velocity_jacobian(kw):
    # wind enters only through the air-relative velocity V - V_wind; with p = q = r = 0 in trim the
    # Coriolis terms vanish, so below the position rows E' = -A[:, u v w] (independent of the step choice)
    tp = trim(PAR, **kw)
    lin = linearize(PAR, tp)
    np.testing.assert_allclose(lin.E[3:], -lin.A[3:, 3:6], rtol=1e-6, atol=1e-7)
    assert np.max(np.abs(lin.E[3:])) > 0.1


def test_ned_wind_frame_is_rotated_body_frame():
    from heliid.model import rotation_nb

    tp = trim(PAR, speed_n=3.0, psi=1.1)
    body, ned = linearize(PAR, tp, wind_frame="body"), linearize(PAR, tp, wind_frame="ned")
    R = rotation_nb(*tp.x[6:9])
    np.testing.assert_allclose(ned.E, body.E @ R.T, rtol=1e-6, atol=1e-8)
    assert ned.disturbances == ["wind_n", "wind_e", "wind_d"]


@pytest.mark.parametrize("channel,amp,kw", [(0, 2e-3, dict(height=0.65)), (1, 2e-3, dict(height=0.65)),
                                            (2, 5e-3, dict(height=0.65)), (3, 5e-4, dict(climb_rate=1.0))])
def test_linear_step_response_matches_nonlinear_simulation(channel, amp, kw):
    # small control step from trim: scipy-integrated nonlinear deviation vs the linear model's exact
    # (matrix-exponential) step response over 0.4 s, errors measured in each state's natural size.
    # The collective case is trimmed in a climb: at hover eq. 10's climb power has a kink (w = 0), where a
    # linearization can only give the mean of the climb and descent slopes.
    from scipy.integrate import solve_ivp
    from scipy.linalg import expm

    from heliid.model import rhs
    from heliid.model.linearize import STATE_STEP_SCALE

    tp = trim(PAR, **kw)
    lin = linearize(PAR, tp)
    pv = PAR.to_vector()
    u = tp.u.copy()
    u[channel] += amp
    xdot = np.empty(23)

    def f(t, x):
        rhs(x, u, np.zeros(3), pv, xdot)
        return xdot.copy()

    t_end = 0.4
    sol = solve_ivp(f, (0, t_end), tp.x, method="DOP853", rtol=1e-10, atol=1e-12)
    rhs(tp.x, tp.u, np.zeros(3), pv, xdot)
    x_ref = tp.x + xdot * t_end                          # the trim itself moves (positions in a climb)
    dx_nl = (sol.y[:, -1] - x_ref) / STATE_STEP_SCALE
    n = 23
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = lin.A, lin.B[:, channel] * amp
    dx_lin = (expm(M * t_end) @ np.r_[np.zeros(n), 1.0])[:n] / STATE_STEP_SCALE
    err = np.abs(dx_nl - dx_lin)
    assert np.max(err) < 0.03 * np.max(np.abs(dx_lin)), (lin.states[int(np.argmax(err))], err.max())
