"""The simulator flying the paper model: closed forms, convergence order, stabilizer, sensors, batch, failure."""

import math

import numpy as np
import pandas as pd
import pytest

from heliid.errors import ParameterError
from heliid.model import HelicopterParams, trim
from heliid.sim import OpenLoop, SensorConfig, manoeuvres, simulate, simulate_batch, wind

PAPER = HelicopterParams.paper()


def _tables_equal(a, b):
    assert set(a.tables) == set(b.tables)
    for k in a.tables:
        pd.testing.assert_frame_equal(a.tables[k], b.tables[k], check_exact=True)


def test_same_seed_same_flight_bit_for_bit():
    m = manoeuvres.doublet(axis="lat", amplitude=0.01)
    a = simulate(PAPER, m, wind=wind.dryden(duration_s=8.0, height_m=5.0, seed=2), seed=7)
    b = simulate(PAPER, m, wind=wind.dryden(duration_s=8.0, height_m=5.0, seed=2), seed=7)
    _tables_equal(a, b)
    c = simulate(PAPER, m, seed=8)
    assert not np.array_equal(a.tables["imu"]["p"].to_numpy(), c.tables["imu"]["p"].to_numpy())


def test_free_fall_with_zero_thrust_matches_closed_form():
    """Air density ~0: no rotor, tail or fuselage forces, so the body must fly a ballistic parabola.

    The speed-flapping derivatives are parameters independent of rho (they would tilt the disc with the
    forward speed and the hub spring k_beta would then pitch the body even without air): switched off.
    """
    p = PAPER.replace(rho=1e-12, speed_flapping=False)
    x0 = np.zeros(23)
    x0[2], x0[3], x0[5] = -200.0, 5.0, -2.0  # 200 m up, 5 m/s forward, climbing 2 m/s
    r = simulate(p, manoeuvres.hover(duration_s=4.0, height_m=200.0), controller=OpenLoop((0, 0, 0, 0)),
                 initial=x0, sensors=SensorConfig(noise=False))
    assert not r.failed
    tr = r.tables["truth"]
    t = tr["time"].to_numpy()
    np.testing.assert_allclose(tr["pos_n"], 5.0 * t, atol=1e-6)
    np.testing.assert_allclose(tr["pos_d"], -200.0 - 2.0 * t + 0.5 * PAPER.g * t**2, atol=1e-6)
    np.testing.assert_allclose(tr[["phi", "theta", "p", "q"]].to_numpy(), 0.0, atol=1e-9)
    np.testing.assert_allclose(r.tables["imu"][["ax", "ay", "az"]].to_numpy(), 0.0, atol=1e-6)


def test_rk4_converges_at_fourth_order():
    """Open loop from a perturbed hover trim; errors at t = 1 s against a dt = 1/16000 s run."""
    tp = trim(PAPER, height=5.0)
    x0 = tp.x.copy()
    x0[9], x0[3] = 0.2, 0.5
    m = manoeuvres.hover(duration_s=1.0)
    kw = dict(controller=OpenLoop(tp.u), initial=x0, sensors=SensorConfig(noise=False, truth_hz=100.0))

    def final(dt):
        tr = simulate(PAPER, m, dt=dt, **kw).tables["truth"]
        return tr.iloc[-1][["pos_n", "u", "v", "w", "phi", "theta", "p", "q", "r", "a_s", "b_s"]].to_numpy()

    ref = final(1 / 16000)
    errs = [np.max(np.abs(final(dt) - ref)) for dt in (1 / 1000, 1 / 2000, 1 / 4000)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.5) & (orders < 4.6)), (errs, orders)


def test_sweep_flight_with_the_stabilizer_stays_within_a_metre():
    m = manoeuvres.tischler_sweep(axis="all", f_min_hz=0.3, f_max_hz=8.0, duration_s=45.0)
    r = simulate(PAPER, m, seed=3)
    assert not r.failed
    tr, ctrl = r.tables["truth"], r.tables["controller"]
    hover = np.array([ctrl[f"ref_pos_{c}"].iloc[0] for c in "ned"])
    dev = np.linalg.norm(tr[["pos_n", "pos_e", "pos_d"]].to_numpy() - hover, axis=1)
    assert dev.max() < 1.0
    assert [s["axis"] for s in r.segments if s["kind"] == "sweep"] == ["lat", "lon", "ped", "col"]


def test_logged_actuators_are_stabilizer_output_plus_excitation():
    """Replay the stabilizer's step function on the logged sensor samples (held, as the loop holds them)."""
    from heliid.sim.stabilizer import lqr_step

    m = manoeuvres.doublet(axis="lat", amplitude=0.02, pulse_s=0.5, lead_s=0.5)
    r = simulate(PAPER, m, duration_s=3.0, seed=5)
    ctrl_obj = r.meta["controller"]
    assert ctrl_obj["name"] == "baseline_lqr"
    from heliid.sim import BaselineStabilizer

    stab = BaselineStabilizer(PAPER, trim(PAPER, height=5.0))
    state, prm = stab.initial_state(None), stab.params_vector()
    imu, att, gps, act, c = (r.tables[k] for k in ("imu", "attitude", "gps", "actuators", "controller"))
    G = gps[["pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d"]].to_numpy()
    A = att[["phi", "theta", "psi"]].to_numpy()
    I = imu[["p", "q", "r", "ax", "ay", "az"]].to_numpy()
    U = act[["delta_lat", "delta_lon", "delta_ped", "delta_col"]].to_numpy()
    times = act["time"].to_numpy()
    # the controller table is logged at 50 Hz: the (here constant) reference at the 200 Hz ticks
    REF = np.column_stack([np.interp(times, c["time"], c[f"ref_{n}"]) for n in (
        "pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "acc_n", "acc_e", "acc_d", "psi")])
    exc = m.excitation_at(times)
    u = np.zeros(4)
    meas = np.zeros(16)
    for i, t in enumerate(times):
        # the latest sample of each sensor at or before t (what the loop holds)
        meas[0:6] = G[np.searchsorted(gps["time"], t, side="right") - 1]
        meas[6:9] = A[np.searchsorted(att["time"], t, side="right") - 1]
        meas[9:15] = I[np.searchsorted(imu["time"], t, side="right") - 1]
        meas[15] = -meas[2]
        lqr_step(float(t), meas, np.array(REF[i]), state, prm, u)  # a writable copy (pandas views are read-only)
        expected = np.clip(u + exc[i], r.meta["u_min"], r.meta["u_max"])
        np.testing.assert_allclose(U[i], expected, rtol=0, atol=1e-12)
    # the doublet is visible in the commanded lateral cyclic
    lat = act["delta_lat"].to_numpy()
    assert lat.max() - lat.min() > 0.03


def test_excitation_table_is_what_the_loop_added_bit_for_bit():
    """Open loop with zero commands: the logged actuators are the excitation alone (inside the limits), so the
    ``excitation`` table (computed outside the loop) must equal them exactly; it is also on the uniform grid."""
    m = manoeuvres.multisine(duration_s=0.8, period_s=0.4, lead_s=0.1, tail_s=0.1, f_max_hz=20.0)
    r = simulate(PAPER, m, controller=OpenLoop(), duration_s=0.6, seed=1)
    assert not r.failed, r.failure
    act = r.tables["actuators"].to_numpy()
    exc = r.tables["excitation"]
    assert list(exc.columns) == ["time", "exc_lat", "exc_lon", "exc_ped", "exc_col"]
    assert np.all(np.abs(exc.to_numpy()[:, 1:]).max(axis=0) > 0.003)  # every axis excited
    np.testing.assert_array_equal(exc.to_numpy(), act)
    # beyond the manoeuvre's grid the loop adds zero, as applied_excitation says
    from heliid.sim.result import applied_excitation

    t = np.array([-1.0, 0.0, m.duration_s + 1.0])
    np.testing.assert_array_equal(applied_excitation(t, m.excitation, m.excitation_dt)[[0, 2]],
                                  [m.excitation[0], np.zeros(4)])
    uni = r.to_flight().uniform
    assert {"exc_lat", "exc_lon", "exc_ped", "exc_col"} <= set(uni.columns)


def test_paper_profile_takes_off_turns_and_lands():
    r = simulate(PAPER, manoeuvres.paper_profile(duration_s=45.0), wind=wind.fan_gust(duration_s=45.0, seed=1),
                 seed=2)
    assert not r.failed, r.failure
    tr = r.tables["truth"]
    t = tr["time"].to_numpy()
    hover = (t > 20) & (t < 28)
    assert np.all(np.abs(tr["height"][hover] - 0.65) < 0.15)
    assert math.degrees(tr["psi"].iloc[np.searchsorted(t, 28.0)]) == pytest.approx(-86.5, abs=5)
    assert tr["height"].iloc[-1] < PAPER.skid_height + 0.01  # back on the ground
    assert [s["name"] for s in r.segments if s["kind"] == "phase"][:3] == ["ground", "takeoff", "hover"]


def test_sensor_noise_statistics():
    cfg = SensorConfig(truth_hz=1000.0)
    r = simulate(PAPER, manoeuvres.hover(duration_s=40.0), sensors=cfg, seed=11)
    tr = r.tables["truth"].set_index("time")

    def truth_at(times, cols):
        idx = np.rint(np.asarray(times) * 1000).astype(int)
        return tr[cols].to_numpy()[idx]

    imu, att, gps = r.tables["imu"], r.tables["attitude"], r.tables["gps"]
    gyro_err = imu[["p", "q", "r"]].to_numpy() - truth_at(imu["time"], ["p", "q", "r"])
    # white noise 0.005 rad/s around a constant bias (sigma 0.002): 8000 samples -> std within ~2 %
    np.testing.assert_allclose(gyro_err.std(axis=0), cfg.gyro_noise_rad_s, rtol=0.06)
    assert np.all(np.abs(gyro_err.mean(axis=0)) < 5 * cfg.gyro_bias_rad_s)
    acc_err = imu[["ax", "ay", "az"]].to_numpy() - truth_at(imu["time"], ["ax", "ay", "az"])
    np.testing.assert_allclose(acc_err.std(axis=0), cfg.accel_noise_m_s2, rtol=0.06)
    # attitude 0.1 deg, 5 ms late
    att_err = att[["phi", "theta"]].to_numpy() - truth_at(att["time"] - 0.005, ["phi", "theta"])
    att_err = att_err[1:]
    np.testing.assert_allclose(att_err.std(axis=0), math.radians(0.1), rtol=0.08)
    # RTK GPS 5 cm / 5 cm/s, 50 ms late (400 samples per axis: ~3.5 % scatter)
    g = gps.iloc[1:]
    pos_err = g[["pos_n", "pos_e", "pos_d"]].to_numpy() - truth_at(g["time"] - 0.05, ["pos_n", "pos_e", "pos_d"])
    vel_err = g[["vel_n", "vel_e", "vel_d"]].to_numpy() - truth_at(g["time"] - 0.05, ["vel_n", "vel_e", "vel_d"])
    np.testing.assert_allclose(pos_err.std(), 0.05, rtol=0.1)
    np.testing.assert_allclose(vel_err.std(), 0.05, rtol=0.1)
    assert abs(pos_err.mean()) < 0.01
    # body velocity estimate = GPS velocity rotated by the measured attitude: ~5 cm/s from the truth
    vel = r.tables["velocity"].iloc[1:]
    body_err = vel[["u", "v", "w"]].to_numpy() - truth_at(vel["time"] - 0.05, ["u", "v", "w"])
    assert body_err.std() == pytest.approx(0.05, rel=0.15)
    assert r.meta["tables_rate_hz"]["gps"] == 10.0 and "wind" not in r.meta["tables_rate_hz"]


def test_gust_test_logs_the_anemometer_and_flight_roundtrip(tmp_path):
    from heliid.logs import read_flight, write_flight

    w = wind.gust_test(duration_s=20.0, on_s=4.0, off_s=3.0)
    r = simulate(PAPER, manoeuvres.hover(duration_s=20.0), wind=w, seed=1)
    an, tr = r.tables["wind"], r.tables["truth"]
    assert len(an) == 20 * 50
    truth_wind = w.at(an["time"].to_numpy())
    np.testing.assert_allclose((an[["wind_n", "wind_e", "wind_d"]].to_numpy() - truth_wind).std(), 0.1, rtol=0.1)
    assert tr["wind_e"].max() > 2.5
    flight = r.to_flight()
    assert {"imu", "attitude", "gps", "actuators", "wind", "truth", "controller", "uniform"} <= set(flight.tables)
    u = flight.tables["uniform"]
    assert {"phi", "p", "ax", "pos_n", "vel_d", "delta_lat", "wind_e", "u", "height"} <= set(u.columns)
    np.testing.assert_allclose(np.diff(u["time"].to_numpy()), 1 / 200, atol=1e-9)
    write_flight(flight, tmp_path / "f")
    back = read_flight(tmp_path / "f")
    pd.testing.assert_frame_equal(back.tables["imu"], flight.tables["imu"])
    assert back.meta["seed"] == 1 and back.segments == flight.segments


def test_batch_equals_individual_flights():
    cases = [
        dict(params=PAPER, manoeuvre=manoeuvres.doublet(axis="lon", amplitude=0.01), seed=1),
        dict(params=PAPER.replace(mass=PAPER.mass * 1.05), manoeuvre=manoeuvres.hover(duration_s=6.0), seed=2,
             wind=wind.dryden(duration_s=6.0, height_m=5.0, seed=4)),
        dict(params=PAPER, manoeuvre=manoeuvres.hover(duration_s=5.0), seed=3, wind=wind.steady(2.0, 45.0)),
    ]
    batch = simulate_batch(cases)
    for case, b in zip(cases, batch):
        _tables_equal(simulate(**case), b)
    assert batch[1].meta["params"]["mass"] == pytest.approx(PAPER.mass * 1.05)


def test_failures_are_reported_not_raised():
    tp = trim(PAPER, height=5.0)
    u = tp.u.copy()
    u[3] = PAPER.servo_col_min  # collective fully down: drops onto the ground
    r = simulate(PAPER, manoeuvres.hover(duration_s=10.0), controller=OpenLoop(u))
    assert r.failed and "ground impact" in r.failure["cause"]
    assert 0.5 < r.failure["time"] < 3.0
    assert r.tables["truth"]["time"].iloc[-1] <= r.failure["time"]
    u = tp.u.copy()
    u[0] = PAPER.servo_lat_max  # full lateral cyclic, no stabilizer: rolls over
    r = simulate(PAPER, manoeuvres.hover(duration_s=10.0), controller=OpenLoop(u))
    assert r.failed and ("attitude" in r.failure["cause"] or "divergence" in r.failure["cause"])
    x0 = tp.x.copy()
    x0[4] = np.nan
    r = simulate(PAPER, manoeuvres.hover(duration_s=1.0), controller=OpenLoop(tp.u), initial=x0)
    assert r.failed and "NaN" in r.failure["cause"] and r.failure["time"] == pytest.approx(1e-3)


def test_bad_inputs_are_parameter_errors():
    with pytest.raises(ParameterError, match="seed"):
        simulate(PAPER, "hover", duration_s=1.0, seed=-1)
    with pytest.raises(ParameterError, match="duration"):
        simulate(PAPER, "hover", duration_s=0.0)
    with pytest.raises(ParameterError, match="unknown keys"):
        simulate_batch([dict(manoeuvre="hover", speed=3)])


def test_aligned_uniform_fallback_interpolates_and_wraps_heading():
    from heliid.sim.result import aligned_uniform

    t = np.arange(0, 2.0, 0.01)
    att = pd.DataFrame({"time": t, "phi": 0.1 * t, "theta": 0 * t,
                        "psi": (3.0 + 0.5 * t + math.pi) % (2 * math.pi) - math.pi})
    imu = pd.DataFrame({"time": np.arange(0, 2.0, 0.005), "p": np.arange(0, 2.0, 0.005) ** 2})
    u = aligned_uniform({"attitude": att, "imu": imu}, rate_hz=50.0)
    np.testing.assert_allclose(np.diff(u["time"]), 0.02)
    np.testing.assert_allclose(u["phi"], 0.1 * u["time"], atol=1e-12)
    np.testing.assert_allclose(u["p"], u["time"] ** 2, atol=1e-4)
    expected = (3.0 + 0.5 * u["time"] + math.pi) % (2 * math.pi) - math.pi
    np.testing.assert_allclose(np.angle(np.exp(1j * (u["psi"] - expected))), 0.0, atol=1e-9)


def test_accelerometer_reads_minus_gravity_in_a_trimmed_hover():
    """At trim dV/dt = 0 and omega = 0: specific force = -g_body = -g [-s_theta, s_phi c_theta, c_phi c_theta]."""
    tp = trim(PAPER, height=5.0)
    r = simulate(PAPER, manoeuvres.hover(duration_s=1.0), controller=OpenLoop(tp.u), initial=tp,
                 sensors=SensorConfig(noise=False))
    phi, th = tp.x[6], tp.x[7]
    expected = -PAPER.g * np.array([-math.sin(th), math.sin(phi) * math.cos(th), math.cos(phi) * math.cos(th)])
    np.testing.assert_allclose(r.tables["imu"][["ax", "ay", "az"]].to_numpy(), np.tile(expected, (200, 1)), atol=1e-6)
    np.testing.assert_allclose(r.tables["truth"][["vel_n", "vel_e", "vel_d"]].to_numpy(), 0.0, atol=1e-6)


def test_lqr_step_refuses_a_state_without_its_scratch():
    """The stabilizer keeps its per-tick scratch at the end of its state (no allocation per tick)."""
    from heliid.sim import BaselineStabilizer
    from heliid.sim.stabilizer import N_STATE_TOTAL, S_DX, lqr_step

    stab = BaselineStabilizer(PAPER, trim(PAPER, height=5.0))
    state, prm = stab.initial_state(None), stab.params_vector()
    assert state.shape == (N_STATE_TOTAL,) and S_DX == len(stab.state_names)
    u = np.zeros(4)
    lqr_step(0.0, np.zeros(16), np.zeros(10), state, prm, u)
    assert np.all(np.isfinite(u))
    with pytest.raises(ValueError, match="too short"):
        lqr_step(0.0, np.zeros(16), np.zeros(10), state[:S_DX], prm, u)
