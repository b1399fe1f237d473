"""Grey-box output error through the simulator: recovers perturbed physical parameters (fixed seed)."""

import numpy as np
import pytest

from heliid.errors import IdentificationError
from heliid.ident.greybox import GreyBox, PlaybackController
from heliid.model import HelicopterParams
from heliid.sim import OpenLoop, manoeuvres, simulate


@pytest.fixture(scope="module")
def flight():
    p = HelicopterParams.paper()
    r = simulate(p, manoeuvres.multisine("all", duration_s=25.0, period_s=10.0, height_m=5.0), seed=3)
    assert r.failure is None
    return p, r.to_flight()


def test_playback_reproduces_open_loop_constant_commands():
    p = HelicopterParams.paper()
    u = np.array([0.01, -0.002, 0.0, 0.02])
    a = simulate(p, manoeuvres.hover(1.0), controller=OpenLoop(u), seed=0)
    b = simulate(p, manoeuvres.hover(1.0), controller=PlaybackController(np.tile(u, (200, 1)), 0.005), seed=0)
    np.testing.assert_array_equal(a.tables["truth"].to_numpy(), b.tables["truth"].to_numpy())


def test_greybox_recovers_rotor_parameters_within_3cr(flight):
    p, f = flight
    names = ["k_beta", "k_lat", "k_lon"]
    p0 = p.replace(k_beta=p.k_beta * 1.2, k_lat=p.k_lat * 1.1, k_lon=p.k_lon * 0.9)
    res = GreyBox(p0, names=names, outputs=("phi", "theta", "p", "q", "r"), max_iter=8).fit(
        [f], segments=[[(2.0, 22.0)]])
    truth = np.array([getattr(p, n) for n in names])
    assert res.converged
    assert np.all(np.abs(res.values - truth) < 0.05 * truth), res.values
    # 3 sigma per parameter: with three parameters a 2-sigma check fails by chance ~14 % of the time
    assert np.all(np.abs(res.values - truth) < 3 * res.cr), (res.values - truth) / res.cr
    assert res.correlation.shape == (3, 3) and np.allclose(np.diag(res.correlation), 1.0)


def test_greybox_bad_names(flight):
    p, _ = flight
    with pytest.raises(IdentificationError, match="not a numeric helicopter parameter"):
        GreyBox(p, names=["k_beta", "warp_drive"])
