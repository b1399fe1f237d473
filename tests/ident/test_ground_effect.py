"""Ground-effect scale from a simulated take-off, hover at 0.65 m and landing (truth known)."""

import numpy as np
import pytest

from heliid.errors import IdentificationError
from heliid.ident.ground_effect import fit_ground_effect
from heliid.model import HelicopterParams
from heliid.sim import manoeuvres, simulate


@pytest.mark.parametrize("truth", [1.0, 0.6])
def test_ge_scale_recovered(truth):
    p = HelicopterParams.paper()
    f = simulate(p.replace(ge_scale=truth), manoeuvres.paper_profile(60.0), seed=4).to_flight()
    res = fit_ground_effect([f], p.replace(ge_scale=0.8))
    assert abs(res.ge_scale - truth) < 0.1 * truth
    assert abs(res.ge_scale - truth) < 3 * res.cr
    # measured thrust ratio grows toward the ground, as the law does
    ratios = [row["ratio_measured"] for row in res.table]
    assert ratios[1] > ratios[-3] > 1.0


def test_high_hover_has_no_ground_effect_data():
    p = HelicopterParams.paper()
    f = simulate(p, manoeuvres.hover(5.0, height_m=5.0), seed=1).to_flight()
    with pytest.raises(IdentificationError, match="ground effect needs take-off"):
        fit_ground_effect([f], p)
    assert np.isfinite(p.ge_scale)
