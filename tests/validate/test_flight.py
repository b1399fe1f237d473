"""Nonlinear scenarios on heliid.sim: the paper's profile, failures as outcomes, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from heliid.errors import ParameterError
from heliid.validate.flight import fly_scenario, main_hover_phase
from heliid.validate.scenarios import SCENARIOS, build_scenario

sim = pytest.importorskip("heliid.sim")


def test_scenarios_build_with_their_phases_and_defaults():
    paper = build_scenario("paper")
    assert paper.duration_s == pytest.approx(1231.0)  # 31 s of fixed phases + the 20-minute hover
    names = [s["name"] for s in paper.manoeuvre.segments if s["kind"] == "phase"]
    assert names == ["ground", "takeoff", "hover", "turn", "hover", "landing", "ground"]
    hold = max(s["t_end"] - s["t_start"] for s in paper.manoeuvre.segments if s["name"] == "hover")
    assert hold == pytest.approx(1200.0)
    # the heading goes to 273.5 deg (= -86.5 deg) and the CG climbs from skid height to 0.65 m
    assert np.degrees(paper.manoeuvre.reference[-1, 9]) % 360 == pytest.approx(273.5)
    assert -paper.manoeuvre.reference[:, 2].min() == pytest.approx(0.65)
    assert -paper.manoeuvre.reference[0, 2] == pytest.approx(0.20)
    # the fan blows 3 m/s toward the set direction (east) during the hover
    t_mid = 600.0
    w = paper.wind.at(np.array([t_mid]))[0]
    assert np.hypot(w[0], w[1]) == pytest.approx(3.0, rel=0.5) and w[1] > 1.0
    for name in SCENARIOS:
        sc = build_scenario(name, duration_s=40.0)
        assert sc.duration_s == 40.0 and sc.manoeuvre.reference.shape[1] == 10


def test_bad_scenarios_are_one_line_errors():
    with pytest.raises(ParameterError, match="unknown scenario"):
        build_scenario("loop_the_loop")
    with pytest.raises(ParameterError, match="no hover"):
        build_scenario("paper", duration_s=20.0)
    with pytest.raises(ParameterError, match="does not take"):
        build_scenario("paper", spin=3)


def test_failed_flight_is_reported_with_time_and_cause_and_same_seed_repeats():
    from heliid.model import HelicopterParams, trim

    p = HelicopterParams.paper()
    u = trim(p, height=0.65).u + np.array([0.15, 0.0, 0.0, 0.0])  # no feedback, full right cyclic: rolls over
    open_loop = sim.OpenLoop(u=u)
    out = fly_scenario("one_minus_cos_gust", {"stab": "stabilizer", "open": open_loop}, duration_s=15.0, seed=4)
    assert not out["stab"].failed
    fo = out["open"]
    assert fo.failed and 0 < fo.failure["time"] < 15.0 and fo.failure["cause"]
    assert [c.passed for c in fo.checks if c.name == "flight_completed"] == [False]
    whole = next(p for p in fo.phases if p["phase"] == "whole")
    assert whole["flown"] and not whole["complete"]
    again = fly_scenario("one_minus_cos_gust", {"stab": "stabilizer"}, duration_s=15.0, seed=4)
    assert again["stab"].phases == out["stab"].phases
    other = fly_scenario("one_minus_cos_gust", {"stab": "stabilizer"}, duration_s=15.0, seed=5)
    assert other["stab"].phases != out["stab"].phases


def test_short_paper_flight_lands_and_reports_every_phase():
    out = fly_scenario("paper", {"stab": "stabilizer"}, duration_s=40.0, seed=1)["stab"]
    assert not out.failed
    kinds = [p["kind"] for p in out.phases]
    assert kinds == ["takeoff", "hover", "turn", "hover", "landing", "whole"]
    land = next(p for p in out.phases if p["kind"] == "landing")
    assert land["touchdown_speed_m_s"] is not None and 0 <= land["touchdown_speed_m_s"] < 2.0
    assert main_hover_phase(out.phases)["phase"] == "hover_2"
    take = out.phases[0]
    assert take["height_overshoot_cm"] >= 0
