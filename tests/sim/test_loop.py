"""The compiled loop on a toy plant with the model's signature: closed forms, rates, latency, batch, failure."""

import math

import numpy as np
import pytest
from numba import njit
from toy_plant import TOY_PVEC, toy_rhs

from heliid.sim.controller import STEP_SIGNATURE, Controller, OpenLoop
from heliid.sim.engine import FlightSetup, run_setups
from heliid.sim.sensors import SensorConfig


def _setup(controller=None, duration=2.0, x0=None, **kw):
    c = controller or OpenLoop()
    if x0 is None:
        x0 = np.zeros(23)
        x0[2] = -100.0
    return FlightSetup(rhs=toy_rhs, pvec=TOY_PVEC, x0=x0, g=9.81, skid_height=0.2, controller=c,
                       controller_state=c.initial_state(None), controller_params=c.params_vector(),
                       duration_s=duration, **kw)


def test_free_fall_matches_closed_form():
    x0 = np.zeros(23)
    x0[2], x0[3], x0[5] = -100.0, 2.0, -1.0  # moving forward and up
    r = run_setups([_setup(x0=x0, duration=3.0, sensors=SensorConfig(noise=False))])[0]
    t = r.truth[:, 0]
    np.testing.assert_allclose(r.truth[:, 1], 2.0 * t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.truth[:, 3], -100.0 - 1.0 * t + 0.5 * 9.81 * t**2, rtol=0, atol=1e-9)
    # the accelerometer reads zero specific force in free fall
    np.testing.assert_allclose(r.imu[:, 4:7], 0.0, atol=1e-9)
    assert r.failure is None


def test_rates_row_counts_and_latency():
    cfg = SensorConfig(noise=False, imu_hz=200, gps_hz=10, gps_latency_s=0.05, attitude_hz=100, truth_hz=50)
    x0 = np.zeros(23)
    x0[2] = -100.0
    r = run_setups([_setup(x0=x0, duration=1.0, sensors=cfg)])[0]
    assert r.imu.shape[0] == 200 and r.gps.shape[0] == 10 and r.attitude.shape[0] == 100
    assert r.truth.shape[0] == 50 and r.actuators.shape[0] == 200
    assert r.controller.shape[0] == 50  # controller table at controller_log_hz (50 Hz), actuators at 200 Hz
    np.testing.assert_allclose(r.controller[:, 0], np.arange(50) / 50)
    np.testing.assert_allclose(np.diff(r.gps[:, 0]), 0.1)
    # GPS position logged at t is the truth at t - 50 ms (free fall: pos_d = -100 + g t^2 / 2)
    t = r.gps[1:, 0]
    np.testing.assert_allclose(r.gps[1:, 3], -100.0 + 0.5 * 9.81 * (t - 0.05) ** 2, atol=1e-9)
    np.testing.assert_allclose(r.gps[1:, 6], 9.81 * (t - 0.05), atol=1e-9)


def test_rate_must_divide_integration_rate():
    from heliid.errors import ParameterError

    with pytest.raises(ParameterError, match="does not divide"):
        run_setups([_setup(sensors=SensorConfig(imu_hz=300))])


def test_excitation_is_added_and_limited_at_the_actuator():
    exc = np.zeros((401, 4))
    exc[:, 3] = np.linspace(0.0, 2.0, 401)  # 200 Hz grid over 2 s, ramps collective past the limit
    s = _setup(excitation=exc, excitation_dt=0.005, u_min=np.full(4, -1.0), u_max=np.full(4, 1.0))
    r = run_setups([s])[0]
    t = r.actuators[:, 0]
    np.testing.assert_allclose(r.actuators[:, 4], np.minimum(t, 1.0), atol=1e-12)


@njit(STEP_SIGNATURE, cache=True)
def _count_step(t, meas, ref, state, params, u_out):
    state[0] += 1.0
    state[1] = t
    for i in range(4):
        u_out[i] = params[0]


class _Counter(Controller):
    step_fn = _count_step
    rate_hz = 50.0
    log_channels = ["calls", "t_last"]

    def initial_state(self, trim):
        return np.zeros(2)

    def params_vector(self):
        return np.array([0.0])


def test_controller_called_at_its_rate_with_zoh():
    r = run_setups([_setup(controller=_Counter(), duration=1.0)])[0]
    assert r.controller.shape[0] == 50
    np.testing.assert_array_equal(r.controller[:, 1], np.arange(1, 51))
    np.testing.assert_allclose(r.controller[:, 2], np.arange(50) / 50.0)


def test_two_controllers_share_the_compiled_loop():
    a = run_setups([_setup(controller=OpenLoop((0, 0, 0, 0.0)))])[0]
    b = run_setups([_setup(controller=_Counter())])[0]
    assert a.controller.shape[1] == 11 and b.controller.shape[1] == 13


def test_batch_equals_individual_runs_and_seed_reproducibility():
    setups = [_setup(seed=s, duration=1.0 + 0.5 * s) for s in range(3)]
    one = [run_setups([s])[0] for s in setups]
    batch = run_setups(setups)
    for a, b in zip(one, batch):
        for name in ("imu", "attitude", "gps", "actuators", "truth", "controller"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    again = run_setups([_setup(seed=1, duration=1.5)])[0]
    np.testing.assert_array_equal(again.imu, one[1].imu)
    assert not np.array_equal(one[0].imu[:10], one[1].imu[:10])


def test_ground_impact_reported_not_raised():
    x0 = np.zeros(23)
    x0[2] = -5.0
    r = run_setups([_setup(x0=x0, duration=3.0)])[0]
    assert r.failure is not None and "ground impact" in r.failure["cause"]
    # falls 4.8 m to the skids: t = sqrt(2 * 4.8 / g)
    assert r.failure["time"] == pytest.approx(math.sqrt(2 * 4.78 / 9.81), abs=0.01)
    assert r.truth[-1, 0] <= r.failure["time"]


def test_chunked_run_with_progress_equals_one_piece():
    from heliid.sim.engine import _Prepared, _run_one

    s = _setup(controller=_Counter(), duration=3.0, seed=4)
    whole = run_setups([s])[0]
    seen = []
    chunked = _run_one(s, _Prepared(s), progress=seen.append, chunk_steps=777)
    for name in ("imu", "attitude", "gps", "actuators", "truth", "controller"):
        np.testing.assert_array_equal(getattr(whole, name), getattr(chunked, name))
    assert seen == sorted(seen) and seen[-1] == 1.0 and len(seen) == 4
    via_api = []
    run_setups([s], progress=via_api.append)
    assert via_api[-1] == 1.0 and len(via_api) >= 2
