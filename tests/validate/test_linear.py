"""Linear closed-loop analysis against closed forms, python-control and independent constructions."""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.stats import norm as normal

from heliid.ident import IdentifiedModel
from heliid.validate import freq
from heliid.validate.linear import LinearController, linear_analysis
from heliid.validate.robust import robustness

from .standins import STATES, attitude_plant, lqr_controller

W = freq.frequency_grid(1e-3, 1e3, 3000)
S = 1j * W


@pytest.mark.parametrize("k,a", [(4.0, 1.5), (0.5, 2.0), (20.0, 0.3)])
def test_phase_margin_of_k_over_s_s_plus_a_matches_closed_form(k, a):
    m = freq.siso_margins(W, k / (S * (S + a)))
    wc = np.sqrt((-a**2 + np.sqrt(a**4 + 4 * k**2)) / 2)  # |L(j wc)| = 1
    assert m["pm_deg"] == pytest.approx(90 - np.degrees(np.arctan(wc / a)), abs=1e-3)
    assert m["w_pm"] == pytest.approx(wc, rel=1e-4)
    assert np.isinf(m["gm_db"])


@pytest.mark.parametrize("k", [0.5, 2.0, 5.0])
def test_gain_margin_of_third_order_loop_matches_closed_form(k):
    # k / (s (s+1)(s+2)): phase -180 deg at sqrt(2), where |L| = k / 6
    m = freq.siso_margins(W, k / (S * (S + 1) * (S + 2)))
    assert m["gm_db"] == pytest.approx(20 * np.log10(6 / k), abs=1e-3)
    assert m["w_gm"] == pytest.approx(np.sqrt(2), rel=1e-4)


def test_margins_agree_with_python_control_on_random_loops():
    rng = np.random.default_rng(3)
    for _ in range(6):
        poles = -rng.uniform(0.2, 5.0, 3)
        k = rng.uniform(1.0, 20.0)
        den = np.poly(poles)
        num = [k * rng.uniform(0.5, 2.0), k]
        L = np.polyval(num, S) / np.polyval(den, S) * np.exp(-0.05 * S)  # with a pure delay
        mine = freq.siso_margins(W, L)
        sysd = control.tf(num, den) * control.tf(*control.pade(0.05, 8))
        gm, pm, _, wpc, wgc, _ = control.stability_margins(sysd)
        if np.isfinite(gm) and gm > 0:
            assert mine["gm_db"] == pytest.approx(20 * np.log10(gm), abs=0.02)
        assert mine["pm_deg"] == pytest.approx(abs(pm), abs=0.05)


def test_unstable_open_loop_has_downward_gain_margin():
    m = freq.siso_margins(W, 3.0 / (S - 1.0))  # stable in closed loop for gains k > 1/3
    assert m["gm_down_db"] == pytest.approx(20 * np.log10(3.0), abs=1e-3)
    assert np.isinf(m["gm_up_db"])
    gm, pm, *_ = control.stability_margins(control.tf([3], [1, -1]))
    assert m["pm_deg"] == pytest.approx(pm, abs=1e-3)


def test_loop_at_a_time_equals_state_space_construction_with_others_closed():
    model = attitude_plant()
    ctrl = lqr_controller(model)
    res = linear_analysis(model, ctrl, w=W)
    A, B, F = model.A, model.B[:, :3], ctrl.F
    rows = {(r["break"], r["channel"]): r for r in res.loops}
    for i, nm in enumerate(ctrl.inputs):  # actuator i open, other actuators closed
        o = [j for j in range(3) if j != i]
        L = control.ss(A + B[:, o] @ F[o], B[:, [i]], -F[[i]], 0)
        gm, pm, *_ = control.stability_margins(L)
        assert rows["actuator", nm]["pm_deg"] == pytest.approx(abs(pm), abs=0.02)
    for j, nm in enumerate(STATES):  # sensor j open
        Fz = F.copy()
        Fz[:, j] = 0
        L = control.ss(A + B @ Fz, B @ F[:, [j]], -np.eye(len(STATES))[[j]], 0)
        gm, pm, *_ = control.stability_margins(L)
        assert rows["sensor", nm]["pm_deg"] == pytest.approx(abs(pm), abs=0.02)


def test_siso_disk_margin_matches_python_control():
    L = control.tf([2.0], [1, 1.2, 1, 0])
    w = freq.frequency_grid(1e-3, 1e3, 4000)
    Ljw = L(1j * w)
    alpha = 1.0 / np.max(np.abs(1 / (1 + Ljw) - 0.5))
    dm = freq.disk_margin_from_alpha(alpha)
    DM, DGM, DPM = control.disk_margins(L, w)
    assert alpha == pytest.approx(DM, rel=1e-9)
    assert dm["disk_gm_db"] == pytest.approx(DGM, rel=1e-6)
    assert dm["disk_pm_deg"] == pytest.approx(DPM, rel=1e-6)


def test_multiloop_disk_margin_matches_python_control_ab13md():
    model = attitude_plant(coupling=1.5)
    ctrl = lqr_controller(model, rho=0.2)
    w = freq.frequency_grid(1e-2, 1e3, 400)
    res = linear_analysis(model, ctrl, w=w)
    P = control.ss(model.A, model.B[:, :3], np.eye(len(STATES)), 0)
    Lu = control.ss([], [], [], -ctrl.F) * P  # loop broken at the actuators, negative feedback
    DM, DGM, DPM = control.disk_margins(Lu, w)
    assert res.disk["actuator"]["alpha"] == pytest.approx(DM, rel=5e-3)
    assert res.disk["actuator"]["disk_pm_deg"] == pytest.approx(DPM, rel=5e-3)


def test_multiloop_disk_margin_of_the_textbook_spinning_body():
    # python-control's docstring example (Seiler et al. 2020): P = [[0,10],[-10,0]], K = [[1,-2],[0,1]]
    P = control.ss([[0, 10], [-10, 0]], np.eye(2), [[1, 10], [-10, 1]], 0)
    K = control.ss([], [], [], [[1, -2], [0, 1]])
    w = freq.frequency_grid(1e-1, 1e3, 800)
    Ljw = np.moveaxis((P * K).frequency_response(w).frdata, -1, 0)
    Sm = np.linalg.inv(np.eye(2) + Ljw)
    alpha = 1 / np.max(freq.mu_upper_diag(Sm - 0.5 * np.eye(2)))
    DM, _, _ = control.disk_margins(P * K, w)
    assert alpha == pytest.approx(DM, rel=5e-3)
    # mu never exceeds the unstructured bound and never goes below the spectral radius
    sv = np.linalg.norm(Sm - 0.5 * np.eye(2), 2, axis=(-2, -1))
    rho = np.max(np.abs(np.linalg.eigvals(Sm - 0.5 * np.eye(2))), -1)
    mu = freq.mu_upper_diag(Sm - 0.5 * np.eye(2), refine=0)
    assert np.all(mu <= sv * (1 + 1e-9)) and np.all(mu >= rho * (1 - 1e-9))


def test_hinf_norm_of_sharp_resonance_matches_slycot():
    A = np.array([[0, 1], [-400.0, -0.004]])
    E, C = np.array([[0], [1.0]]), np.array([[1.0, 0], [0, 0.1]])
    val, wp = freq.hinf_norm_ss(A, E, C)
    ref = control.norm(control.ss(A, E, C, np.zeros((2, 1))), "inf", method="slycot", tol=1e-10)
    assert val == pytest.approx(ref, rel=1e-6)
    assert wp == pytest.approx(20.0, rel=1e-3)


def test_wind_hinf_norm_of_closed_loop_matches_python_control():
    model = attitude_plant()
    ctrl = lqr_controller(model)
    res = linear_analysis(model, ctrl)
    Acl = model.A + model.B[:, :3] @ ctrl.F
    idx = [STATES.index(s) for s in res.hinf["outputs"]]
    ref = control.norm(control.ss(Acl, model.E, np.eye(len(STATES))[idx], 0), "inf", method="slycot")
    assert res.hinf["value"] == pytest.approx(ref, rel=1e-6)


def _second_order_delay(w, wn, zeta, tau):
    s = 1j * w
    return wn**2 / (s**2 + 2 * zeta * wn * s + wn**2) * np.exp(-tau * s)


@pytest.mark.parametrize("wn,zeta,tau", [(5.0, 0.7, 0.1), (12.0, 0.4, 0.03), (3.0, 1.0, 0.2)])
def test_bandwidth_and_phase_delay_of_delayed_second_order_system(wn, zeta, tau):
    w = freq.frequency_grid(1e-2, 1e3, 6000)
    got = freq.bandwidth_phase_delay(w, _second_order_delay(w, wn, zeta, tau))

    def phase_deg(x):  # continuous analytic phase
        return np.degrees(-np.arctan2(2 * zeta * wn * x, wn**2 - x**2) - x * tau)

    def gain_db(x):
        return 20 * np.log10(np.abs(_second_order_delay(np.array([x]), wn, zeta, 0.0))[0])

    w180 = brentq(lambda x: phase_deg(x) + 180, 1e-3, 1e3)
    w135 = brentq(lambda x: phase_deg(x) + 135, 1e-3, w180)
    wg = brentq(lambda x: gain_db(x) - gain_db(w180) - 6, 1e-3, w180)
    tau_p = -(phase_deg(2 * w180) + 180) / (57.3 * 2 * w180)
    assert got["w180"] == pytest.approx(w180, rel=1e-4)
    assert got["bandwidth_phase"] == pytest.approx(w135, rel=1e-4)
    assert got["bandwidth_gain"] == pytest.approx(wg, rel=1e-4)
    assert got["bandwidth"] == pytest.approx(min(w135, wg), rel=1e-4)
    assert got["phase_delay_s"] == pytest.approx(tau_p, rel=1e-3)


def test_pure_delay_integrator_phase_delay_is_half_the_delay():
    # K/s e^{-tau s}: w180 = pi/(2 tau), phase at 2 w180 is -270 deg -> tau_p = tau/2 * (180/pi)/57.3
    tau = 0.08
    w = freq.frequency_grid(1e-2, 1e3, 6000)
    got = freq.bandwidth_phase_delay(w, 3.0 / (1j * w) * np.exp(-1j * w * tau))
    assert got["w180"] == pytest.approx(np.pi / (2 * tau), rel=1e-4)
    assert got["phase_delay_s"] == pytest.approx(tau / 2 * (180 / np.pi) / 57.3, rel=1e-4)
    assert got["bandwidth_phase"] == pytest.approx(np.pi / (4 * tau), rel=1e-4)


def test_disturbance_rejection_bandwidth_of_first_order_loop():
    # L = k/s: S = s/(s+k), |S| = r = 10^(-3/20) at w = k r / sqrt(1 - r^2); peak 0 dB at high frequency
    k = 2.5
    r = 10 ** (-3 / 20)
    sm = freq.sensitivity_metrics(W, 1 / (1 + k / S))
    assert sm["drb"] == pytest.approx(k * r / np.sqrt(1 - r**2), rel=1e-5)
    assert sm["peak_db"] == pytest.approx(0.0, abs=1e-3)


def _scalar_model(mu, sd):
    return IdentifiedModel(A=[[mu]], B=[[2.0]], C=[[1.0]], D=[[0.0]], states=["p"], inputs=["delta_lat"],
                           outputs=["p"], parameters=[{"name": "Lp", "value": mu}],
                           parameter_map=[{"parameter": "Lp", "matrix": "A", "row": 0, "col": 0}],
                           covariance={"names": ["Lp"], "matrix": [[sd**2]]})


def test_robustness_stable_share_matches_gaussian_probability():
    # closed-loop pole a - 2 k with a ~ N(mu, sd): stable iff a < 2 k
    mu, sd, k = 0.5, 1.0, 0.6
    model = _scalar_model(mu, sd)
    ctrl = LinearController(F=[[-k]], states=["p"], inputs=["delta_lat"])
    res = robustness(model, ctrl, n=4000, seed=11)
    expect = normal.cdf((2 * k - mu) / sd)
    assert abs(res.share_stable - expect) < 4 * np.sqrt(expect * (1 - expect) / 4000)
    assert res.worst["n_unstable"] == round((1 - res.share_stable) * 4000)
    # the same seed draws the same models
    assert robustness(model, ctrl, n=4000, seed=11).share_stable == res.share_stable


def test_robustness_of_nominal_model_reproduces_nominal_analysis():
    model = attitude_plant(delay_s=0.02)
    ctrl = lqr_controller(model)
    w = freq.frequency_grid(1e-2, 1e3, 1500)
    nom = linear_analysis(model, ctrl, w=w)
    rob = robustness(model, ctrl, models=[model], w=w)
    row = rob.samples.iloc[0]
    for r in nom.loops:
        tag = "act" if r["break"] == "actuator" else "sen"
        assert row[f"pm_deg_{tag}_{r['channel']}"] == pytest.approx(r["pm_deg"], abs=1e-6)
    assert row["hinf_wind"] == pytest.approx(nom.hinf["value"], rel=1e-4)


def test_robustness_spreads_with_the_covariance():
    model = attitude_plant()
    res = robustness(model, lqr_controller(model), n=200, seed=1)
    assert res.n == 200 and len(res.samples) == 200
    h = res.summary["hinf_wind"]
    assert h["min"] < h["median"] < h["max"]


def test_unstable_closed_loop_fails_the_checks():
    model = attitude_plant()
    ctrl = LinearController(F=np.zeros((3, len(STATES))) + 0.0, states=list(STATES), inputs=model.inputs[:3])
    ctrl.F[0, STATES.index("phi")] = +0.5  # positive feedback on roll
    res = linear_analysis(model, ctrl)
    assert not res.stable
    assert [c.passed for c in res.checks if c.name == "closed_loop_stable"] == [False]


def test_loop_gain_margins_match_a_closed_loop_eigenvalue_sweep():
    """Independent oracle: scale one loop by k and find where the closed loop goes unstable."""
    model = attitude_plant(coupling=0.8, delay_s=0.0)
    ctrl = lqr_controller(model, rho=6.0)
    # two cascaded first-order servo lags (15 rad/s) in each input make the gain margins finite
    n, a = len(STATES), 15.0
    A = np.block([[model.A, model.B[:, :3], np.zeros((n, 3))],
                  [np.zeros((3, n)), -a * np.eye(3), a * np.eye(3)],
                  [np.zeros((3, n + 3)), -a * np.eye(3)]])
    B = np.vstack([np.zeros((n + 3, 3)), a * np.eye(3)])
    names = STATES + ["s_lat", "s_lon", "s_ped", "t_lat", "t_lon", "t_ped"]
    from heliid.ident import IdentifiedModel

    plant = IdentifiedModel(A=A, B=np.hstack([B, np.zeros((n + 6, 1))]), C=np.eye(n + 6), D=np.zeros((n + 6, 4)),
                            states=names, inputs=model.inputs, outputs=names)
    F = np.hstack([ctrl.F, np.zeros((3, 6))])
    lc = LinearController(F=F, states=names, inputs=model.inputs[:3])
    res = linear_analysis(plant, lc, w=freq.frequency_grid(1e-2, 1e4, 4000))
    assert res.stable
    rows = {(r["break"], r["channel"]): r for r in res.loops}
    ks = np.exp(np.linspace(np.log(0.05), np.log(20.0), 4001))
    for i, nm in enumerate(model.inputs[:3]):
        def unstable(k, i=i):
            Kc = np.eye(3)
            Kc[i, i] = k
            return np.max(np.linalg.eigvals(A + B @ Kc @ F).real) >= 0

        up = next((k for k in ks if k > 1 and unstable(k)), None)
        r = rows["actuator", nm]
        assert up is not None and 10 ** (r["gm_up_db"] / 20) == pytest.approx(up, rel=3e-3)


def test_input_uncertainty_of_an_exactly_multiplicative_spread():
    from heliid.validate.robust import input_uncertainty

    # only the input gain is uncertain: P_k = P0 (1 + d_k) exactly, d_k = (b_k - b0) / b0
    b0, k = 2.0, 1.5
    model = IdentifiedModel(A=[[-1.0]], B=[[b0]], C=[[1.0]], D=[[0.0]], states=["p"], inputs=["delta_lat"],
                            outputs=["p"], parameters=[{"name": "Lb", "value": b0}],
                            parameter_map=[{"parameter": "Lb", "matrix": "B", "row": 0, "col": 0}],
                            covariance={"names": ["Lb"], "matrix": [[0.3**2]]})
    ctrl = LinearController(F=[[-k]], states=["p"], inputs=["delta_lat"])
    models = model.sample(300, np.random.default_rng(2))
    w = freq.frequency_grid(1e-3, 1e3, 300)
    iu = input_uncertainty(model, ctrl, models, w=w)
    d = np.array([abs(m.B[0, 0] - b0) / b0 for m in models])
    assert iu["l_I_max"] == pytest.approx(d.max(), rel=1e-9)
    assert iu["unexplained_max"] < 1e-9 and iu["covers"]
    t_peak = 2 * k * b0 / 2 / (1 + k * b0)  # |T| = k b0 / |jw + 1 + k b0|, largest at w -> 0
    assert iu["rs_peak"] == pytest.approx(t_peak * d.max(), rel=1e-4)
    assert iu["robustly_stable"] == (t_peak * d.max() < 1)
    W = iu["weight"]
    Wjw = np.abs((W["tau_s"] * 1j * w + W["r0"]) / (W["tau_s"] * 1j * w / W["r_inf"] + 1))
    assert np.all(Wjw >= iu["l_I"] - 1e-12)
