"""Flying the exported controllers in heliid.sim's compiled loop: hover, fan gust, take-off and landing."""

import numpy as np
import pytest

from heliid.control import load_controller, synthesize


@pytest.fixture(scope="module")
def designs(physical_model):
    return {k: synthesize(physical_model, kind=k) for k in ("hinf_ppc", "lqr", "pid")}


@pytest.mark.parametrize("kind", ["hinf_ppc", "lqr", "pid"])
def test_hover_in_fan_gust_holds_position(designs, kind, tmp_path):
    from heliid.model import HelicopterParams
    from heliid.sim import simulate
    from heliid.sim.wind import fan_gust

    path = designs[kind].save(tmp_path / "C.json")
    ctrl = load_controller(path)
    wind = fan_gust(peak_m_s=3.0, t_on_s=2.0, ramp_s=2.0, hold_s=6.0, duration_s=16.0, seed=1)
    r = simulate(HelicopterParams.paper(), "hover", wind=wind, controller=ctrl, duration_s=16.0, seed=3)
    assert not r.failed, r.failure
    tr = r.tables["truth"]
    horiz = np.hypot(tr["pos_n"], tr["pos_e"])
    # the 3 m/s side gust: the prescribed-performance loops hold tighter than the cascaded PID
    assert horiz.max() < (1.0 if kind == "pid" else 0.3)
    assert np.abs(tr["pos_d"] + 5.0).max() < (0.5 if kind == "pid" else 0.25)
    if kind != "pid":
        ct = r.tables["controller"]
        assert {"phi_out", "theta_out", "psi_out", "delta_col", "bound_violations"} <= set(ct.columns)
        # the funnel is respected at every step through the 3 m/s gust (eqs. 26-29): no clamped step, |e_i| < 1
        assert ct["bound_violations"].iloc[-1] == 0 and ct["first_violation_t"].iloc[-1] == -1
        e_max = designs[kind]["outer"]["e_max"]
        assert np.abs(ct[["e_x", "e_y", "e_z"]].to_numpy()).max() < e_max


def test_undersized_funnel_is_reported_violated(physical_model):
    from heliid.model import HelicopterParams
    from heliid.sim import simulate
    from heliid.sim.wind import fan_gust

    # a 2 cm vertical band (tau_z_inf = 0.07 m/s) is below the RTK noise alone: the bound must be reported broken
    d = synthesize(physical_model, config={"outer": {"pos_allow_m": [0.3, 0.3, 0.02]}})
    wind = fan_gust(peak_m_s=3.0, t_on_s=2.0, ramp_s=2.0, hold_s=6.0, duration_s=16.0, seed=1)
    r = simulate(HelicopterParams.paper(), "hover", wind=wind, controller=load_controller(d), duration_s=16.0, seed=3)
    ct = r.tables["controller"]
    assert ct["bound_violations"].iloc[-1] > 0 and ct["first_violation_t"].iloc[-1] >= 0
    assert np.abs(ct["e_z"].to_numpy()).max() >= d["outer"]["e_max"]


def test_still_air_hover_keeps_prescribed_bounds(designs):
    from heliid.model import HelicopterParams
    from heliid.sim import simulate

    r = simulate(HelicopterParams.paper(), "hover", controller=load_controller(designs["hinf_ppc"]),
                 duration_s=20.0, seed=5)
    ct = r.tables["controller"]
    assert ct["bound_violations"].iloc[-1] == 0 and ct["first_violation_t"].iloc[-1] == -1
    assert ct["engaged"].iloc[-1] == 1
    tau = ct[["tau_x", "tau_y", "tau_z"]].to_numpy()
    assert np.all(np.diff(tau, axis=0) <= 1e-12)  # eq. 27: performance functions decrease monotonically
    np.testing.assert_allclose(tau[-1], designs["hinf_ppc"]["outer"]["tau_inf"], rtol=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["hinf_ppc", "lqr", "pid"])
def test_takeoff_and_landing(kind):
    from heliid.model import HelicopterParams, linearize, trim
    from heliid.sim import build_manoeuvre, simulate

    p = HelicopterParams.paper()
    model = linearize(p, trim(p, height=0.65)).reduce("paper9").to_model()
    ctrl = load_controller(synthesize(model, kind=kind))
    r = simulate(p, build_manoeuvre("paper_profile", duration_s=40.0), controller=ctrl, seed=2)
    assert not r.failed, r.failure
    tr = r.tables["truth"]
    t = tr["time"].to_numpy()
    h = tr["height"].to_numpy()
    hover = (t > 9.0) & (t < 13.0)
    assert np.abs(h[hover] - 0.65).max() < 0.1  # took off and reached the hover height
    assert np.hypot(tr["pos_n"], tr["pos_e"]).max() < (0.6 if kind == "pid" else 0.3)
    turned = (t > 24.0) & (t < 30.0)  # hover after the turn, before the landing starts
    assert np.abs(tr["psi"].to_numpy()[turned] - np.radians(273.5 - 360)).max() < 0.1  # turned to 273.5 deg
    assert h[-1] < 0.21  # landed again (standing on the skids, CG 0.20 m above ground)
    if kind != "pid":
        # the outer loop hands over to the ground ease bumplessly where the reference reaches the ground (the
        # skids still 5 cm up): no climb after it, and a gentle touchdown (measured 0.12-0.13 m/s). Stepping the
        # collective back to trim there ballooned the helicopter (here +1.3 cm and 0.24 m/s; on the demo's
        # paper scenario +10 cm and 0.54 m/s)
        ref_h = -r.tables["controller"]["ref_pos_d"].to_numpy()
        ct_t = r.tables["controller"]["time"].to_numpy()
        t_ref_down = ct_t[np.flatnonzero((ref_h <= p.skid_height + 0.005) & (ct_t > 20.0))[0]]
        after = t >= t_ref_down
        assert h[after].max() - h[after][0] < 0.01, h[after].max() - h[after][0]
        k = np.flatnonzero(after & (h <= p.skid_height + 0.01))[0]
        assert tr["vel_d"].to_numpy()[k] < 0.2, tr["vel_d"].to_numpy()[k]


def test_navigation_filter_does_not_step_the_funnel_at_each_gps_fix(physical_model):
    """The controllers' navigation filter (design.CONTROLLER_NAVIGATION, 0.05 / 0.05 / 0.03 m/s^2/sqrt(Hz))
    against the stabilizer's 0.3 on every axis, same 3 m/s fan-gust hover: with 0.3 the estimate follows each
    10 Hz RTK fix and e_i (eq. 26) jumps by up to 0.61 of the funnel between logged steps (z); the default
    keeps those steps below 0.25 (measured 0.16) and e_z's peak lower (0.77 against 0.95)."""
    from heliid.model import HelicopterParams
    from heliid.sim import simulate
    from heliid.sim.wind import fan_gust

    wind = fan_gust(peak_m_s=3.0, t_on_s=2.0, ramp_s=2.0, hold_s=6.0, duration_s=16.0, seed=1)
    out = {}
    for label, cfg in (("default", {}), ("stabilizer's", {"navigation": {"accel_psd_m_s2": 0.3}})):
        d = synthesize(physical_model, kind="hinf_ppc", config=cfg)
        r = simulate(HelicopterParams.paper(), "hover", wind=wind, controller=load_controller(d), duration_s=16.0,
                     seed=3)
        assert not r.failed, r.failure
        ct = r.tables["controller"]
        e = ct[["e_x", "e_y", "e_z"]].to_numpy()[ct["engaged"].to_numpy() > 0]
        out[label] = (np.abs(np.diff(e, axis=0)).max(axis=0), np.abs(e).max(axis=0))
    assert np.all(out["default"][0] < 0.25), out
    assert out["stabilizer's"][0][2] > 0.4, out  # the control case: the former filter does step the funnel
    assert out["default"][1][2] < out["stabilizer's"][1][2] - 0.1, out
