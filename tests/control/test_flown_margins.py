"""The attitude loop AS FLOWN (200 Hz discrete observer-based controller on the ZOH-sampled model) keeps
the classical margins: checked by heliid.validate.flown_analysis, an analysis independent of the design.

Before the yaw_int observer / lat-lon weight fix (docs/control.md, "As flown") the heading loop had
GM 0.9 dB / PM 6 deg at the r and psi sensors and a multiloop sensor disk GM of 0.4 dB: this fails.
"""

import math

import pytest

from heliid.control import synthesize
from heliid.validate import flown_analysis


@pytest.mark.parametrize("kind", ["hinf_ppc", "lqr"])
def test_margins_as_flown_on_physical_model(physical_model, kind):
    d = synthesize(physical_model, kind=kind)
    la = flown_analysis(physical_model, d.to_dict())
    # no deadbeat (z = 0) controller mode: every pole maps to a finite s = ln(z)/h for the report
    assert all(math.isfinite(p["real"]) and math.isfinite(p["imag"]) for p in la.poles)
    assert la.disk["actuator"]["disk_gm_db"] >= 6.0, la.disk
    assert la.disk["sensor"]["disk_gm_db"] >= 6.0, la.disk
    for row in la.loops:  # every loop-at-a-time break, actuators and sensors
        assert row["gm_db"] >= 6.0, row
        assert row["pm_deg"] >= 45.0, row
    assert all(c.passed is not False for c in la.checks if c.name in ("closed_loop_stable", "gain_margin_db",
                                                                       "phase_margin_deg", "disk_gain_margin_db"))
