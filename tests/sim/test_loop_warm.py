"""The loop's warm-started rhs (paper model): within round-off of the cold rhs, chunk- and batch-invariant."""

import numpy as np

from heliid.model import HelicopterParams, dynamics
from heliid.sim import engine, manoeuvres, wind
from heliid.sim.engine import _Prepared, _run_one, run_setups
from heliid.sim.simulate import _prepare

PAPER = HelicopterParams.paper()


def _setup(seed=1, duration=4.0):
    return _prepare(PAPER, manoeuvres.build_manoeuvre("tischler_sweep"), seed=seed, duration_s=duration,
                    wind=wind.dryden(w20_m_s=5.0, height_m=5.0, duration_s=duration, seed=seed)).setup


def test_paper_model_flies_warm_and_matches_the_cold_rhs(monkeypatch):
    s = _setup()
    assert engine.warm_variant(s) is dynamics.rhs_warm and _Prepared(s).icfg[engine.L.I_WARM] == 1
    warm = run_setups([s])[0]
    monkeypatch.setattr(engine, "warm_variant", lambda s: None)
    cold = run_setups([s])[0]
    assert warm.failure is None and cold.failure is None
    # same flight to round-off: positions, velocities, attitude, rates, flapping, servos
    np.testing.assert_allclose(warm.truth, cold.truth, rtol=0, atol=1e-9)
    np.testing.assert_allclose(warm.actuators, cold.actuators, rtol=0, atol=1e-9)


def test_warm_scratch_is_carried_across_chunks_and_batch_flights():
    s = _setup(seed=2, duration=3.0)
    whole = run_setups([s])[0]
    chunked = _run_one(s, _Prepared(s), progress=lambda f: None, chunk_steps=777)
    batch = run_setups([_setup(seed=3, duration=2.0), s])[1]
    for name in ("imu", "attitude", "gps", "actuators", "truth", "controller"):
        np.testing.assert_array_equal(getattr(whole, name), getattr(chunked, name))
        np.testing.assert_array_equal(getattr(whole, name), getattr(batch, name))
