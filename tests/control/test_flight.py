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
    assert horiz.max() < 1.0
    assert np.abs(tr["pos_d"] + 5.0).max() < 0.5
    if kind != "pid":
        ct = r.tables["controller"]
        assert {"phi_out", "theta_out", "psi_out", "delta_col", "bound_violations"} <= set(ct.columns)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["hinf_ppc", "pid"])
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
    assert np.abs(h[hover] - 0.65).max() < 0.2  # took off and reached the hover height
    assert h[-1] < 0.25  # landed again
