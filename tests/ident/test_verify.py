"""Verification metrics (closed forms) and verification of synthetic models with known truth."""

import numpy as np
import pandas as pd
import pytest

from heliid.errors import IdentificationError
from heliid.ident.model_file import IdentifiedModel
from heliid.ident.time import simulate_linear
from heliid.ident.verify import j_rms, residual_analysis, tic, verify

A = np.array([[0.0, 1.0, 0.0], [0.0, -3.0, 20.0], [0.0, -1.0, -12.0]])  # theta, q, a_s (attitude-like)
B = np.array([[0.0], [0.0], [6.0]])
STATES, INPUTS, OUTPUTS = ["theta", "q", "a_s"], ["delta_lon"], ["theta", "q"]
C = np.array([[1.0, 0, 0], [0, 1.0, 0]])


def test_tic_closed_forms():
    rng = np.random.default_rng(0)
    y = rng.normal(size=(500, 2))
    np.testing.assert_allclose(tic(y, y), 0.0)
    np.testing.assert_allclose(tic(y, np.zeros_like(y)), 1.0)
    np.testing.assert_allclose(tic(y, -y), 1.0)
    for c in (0.5, 2.0, 0.9):
        np.testing.assert_allclose(tic(y, c * y), abs(1 - c) / (1 + c))


def test_j_rms_units():
    y = np.zeros((10, 2))
    yh = np.column_stack([np.full(10, np.radians(1.0)), np.full(10, 0.3048)])  # 1 deg and 1 ft/s errors
    assert j_rms(y, yh, ["phi", "u"]) == pytest.approx(1.0)


def test_residual_whiteness_detects_colour():
    rng = np.random.default_rng(1)
    e = rng.normal(size=(3000, 1))
    u = rng.normal(size=(3000, 1))
    ra = residual_analysis(e, u)
    assert ra.white[0] and ra.outside_auto[0] <= 0.15 and ra.outside_cross[0, 0] <= 0.15
    ar = np.zeros(3000)
    for k in range(1, 3000):
        ar[k] = 0.8 * ar[k - 1] + e[k, 0]
    ra2 = residual_analysis(ar[:, None], u)
    assert not ra2.white[0] and ra2.outside_auto[0] > 0.5
    # residual containing the input: cross-correlation flagged at lag 0
    ra3 = residual_analysis(e + 0.5 * u, u)
    assert abs(ra3.crosscorr[0, 0, 25]) > 5 * ra3.bound


def _flight(A, B, seed=0, T=40.0):
    rng = np.random.default_rng(seed)
    tf = np.arange(0, T, 1e-3)
    u = np.zeros(len(tf))
    for t0 in np.arange(2.0, T - 5, 6.0):  # 3-2-1-1 sequences
        for a, b, s in ((0, 3, 1), (3, 5, -1), (5, 6, 1), (6, 7, -1)):
            u[(tf >= t0 + 0.24 * a - 1e-9) & (tf < t0 + 0.24 * b - 1e-9)] = 0.02 * s  # on the 50 Hz grid
    y = simulate_linear(A, B, C, np.zeros((2, 1)), u[:, None] + 0.01, 1e-3)[::20]
    t, u = tf[::20], u[::20] + 0.01  # trim input 0.01
    y = y + rng.normal(0, [0.0005, 0.003], y.shape) + [0.02, 0.0]
    return pd.DataFrame({"time": t, "theta": y[:, 0], "q": y[:, 1], "delta_lon": u})


def _model(A, B):
    return IdentifiedModel(A=A, B=B, C=C, D=np.zeros((2, 1)), states=STATES, inputs=INPUTS, outputs=OUTPUTS,
                           trim={"u": {"delta_lon": 0.01}})


def test_verify_correct_model_passes_with_white_residuals():
    df = _flight(A, B)
    res = verify(_model(A, B), df, window_s=None)
    assert res.passed
    # a correct model's TIC is noise-limited: rms(noise) / (rms(y) + rms(y_hat))
    q = df["q"].to_numpy()
    noise_tic = 0.003 / (np.sqrt(np.mean(q**2)) + np.sqrt(np.nanmean(res.y_hat[:, 1] ** 2)))
    assert res.tic["q"] == pytest.approx(noise_tic, rel=0.15)
    assert all(res.residuals.white)
    assert res.rms_error["q"] == pytest.approx(0.003, rel=0.15)


def test_verify_wrong_model_is_worse_and_coloured_and_flagged():
    df = _flight(A, B)
    good = verify(_model(A, B), df, window_s=None)
    Bw = B * 0.5
    Aw = A.copy()
    Aw[1, 2] = 8.0
    bad = verify(_model(Aw, Bw), df, window_s=None)
    assert bad.tic["q"] > 3 * good.tic["q"]
    assert not any(bad.residuals.white)
    assert "q" in bad.flagged or bad.tic["q"] > 0.1
    worse = verify(_model(Aw, -Bw), df, window_s=None)
    assert not worse.passed and "q" in worse.flagged


def test_verify_unstable_model_uses_windows():
    Au = A.copy()
    Au[1, 0] = 2.0  # pitch divergence
    assert np.max(np.linalg.eigvals(Au).real) > 0.05
    df = _flight(Au, B, T=30.0)
    res = verify(_model(Au, B), df)
    assert res.window_s == 5.0 and res.passed
    png = res.plot_png()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_verify_bad_inputs():
    df = _flight(A, B).drop(columns=["delta_lon"])
    with pytest.raises(IdentificationError, match="no input channel"):
        verify(_model(A, B), df)
    with pytest.raises(IdentificationError, match="only"):
        verify(_model(A, B), _flight(A, B), t_start=1e6)
    res = verify(_model(A, B), _flight(A, B).drop(columns=["q"]), window_s=None)
    assert res.outputs == ["theta"] and "not measured" in res.notes[0]


def test_verify_simulates_the_models_series_servos():
    import scipy.signal

    df = _flight(A, B)
    # the same flight flown through a known servo (10 rad/s) in series with the input
    servo = scipy.signal.TransferFunction([100.0], [1.0, 12.0, 100.0])
    tf = np.arange(0, 40.0, 1e-3)
    u = np.interp(tf, df["time"], df["delta_lon"] - 0.01)
    u = np.where(np.isclose(np.round(tf / 0.02) * 0.02, tf), u, np.nan)
    u = pd.Series(u).ffill().to_numpy()  # the logged command held between the 50 Hz samples
    us = scipy.signal.lsim(servo, u, tf)[1]
    y = simulate_linear(A, B, C, np.zeros((2, 1)), us[:, None], 1e-3)[::20]
    rng = np.random.default_rng(1)
    df = df.assign(theta=y[:, 0] + rng.normal(0, 0.0005, len(y)) + 0.02, q=y[:, 1] + rng.normal(0, 0.003, len(y)))
    m = _model(A, B)
    m.extra["structure_definition"] = {"series_actuators": {"delta_lon": [10.0, 0.6, 2]}}
    with_servo = verify(m, df, window_s=None)
    without = verify(m, df, window_s=None, actuators=None)
    assert any("series servos of delta_lon" in n for n in with_servo.notes)
    assert with_servo.tic["q"] < 0.5 * without.tic["q"], (with_servo.tic, without.tic)
    assert with_servo.rms_error["q"] == pytest.approx(0.003, rel=0.2)


def test_doublet_sequence_verification_flight():
    from heliid.errors import ParameterError
    from heliid.sim.verification_flights import VERIFICATION_AMPLITUDE, doublet_sequence

    m = doublet_sequence(("lat", "lon", "ped"), pulse_s=0.5, rest_s=3.0, lead_s=2.0)
    assert m.duration_s == pytest.approx(2.0 + 3 * (1.0 + 3.0))
    assert [s["axis"] for s in m.segments] == ["lat", "lon", "ped"]
    t = np.array([2.25, 2.75, 3.5, 6.25, 6.75, 10.25, 10.75, 12.0])
    e = m.excitation_at(t)
    a = VERIFICATION_AMPLITUDE
    expected = np.zeros((len(t), 4))
    expected[0, 0], expected[1, 0] = a["lat"], -a["lat"]
    expected[3, 1], expected[4, 1] = a["lon"], -a["lon"]
    expected[5, 2], expected[6, 2] = a["ped"], -a["ped"]
    np.testing.assert_allclose(e, expected)
    assert doublet_sequence("col", amplitudes={"col": 0.001}).excitation.max() == pytest.approx(0.001)
    with pytest.raises(ParameterError, match="unknown axis"):
        doublet_sequence(("lat", "yaw"))


# ------------------------------------------------------------------------------- the measured wind through E'
A_W = np.array([[-2.0, 0.5], [0.3, -1.5]])  # p, r: a stable lateral-directional pair
B_W = np.array([[20.0, 0.0], [0.0, -15.0]])  # delta_lat, delta_ped
E_W = np.array([[0.0, 0.19, -0.07], [0.05, -1.3, 0.77]])  # per body wind u, v, w (m/s)
PSI_W = 0.3  # heading (rad): the anemometer's NED wind is not the body wind


def _wind_flight(seed=0, T=60.0, wind_noise=0.0):
    """p, r from scipy.signal.lsim (the independent oracle) driven by controls and a body wind; the table
    logs the NED wind an anemometer would (V_ned = Rz(psi) V_body at level attitude)."""
    import scipy.signal

    rng = np.random.default_rng(seed)
    t = np.arange(0, T, 0.02)
    u = np.column_stack([sum(0.01 * np.sin(2 * np.pi * f * t + rng.uniform(0, 6)) for f in np.geomspace(0.1, 2, 8))
                         for _ in range(2)])
    steps = 3.0 * ((t % 20) > 10)  # a fan switched 0 <-> 3 m/s across the nose
    gust = [sum(0.3 * np.sin(2 * np.pi * f * t + rng.uniform(0, 6)) for f in np.geomspace(0.05, 1.5, 10))
            for _ in range(3)]
    wb = np.column_stack([gust[0], scipy.signal.lfilter([0.05], [1, -0.95], steps) + gust[1], 0.5 * gust[2]])
    sys = scipy.signal.StateSpace(A_W, np.hstack([B_W, E_W]), np.eye(2), np.zeros((2, 5)))
    _, y, _ = scipy.signal.lsim(sys, np.hstack([u, wb]), t)
    c, s = np.cos(PSI_W), np.sin(PSI_W)
    wn, we = c * wb[:, 0] - s * wb[:, 1], s * wb[:, 0] + c * wb[:, 1]
    noise = rng.normal(0, 0.002, y.shape)
    df = pd.DataFrame({"time": t, "p": y[:, 0] + noise[:, 0], "r": y[:, 1] + noise[:, 1],
                       "phi": 0.0, "theta": 0.0, "psi": PSI_W, "delta_lat": u[:, 0], "delta_ped": u[:, 1],
                       "wind_n": wn + rng.normal(0, wind_noise, len(t)),
                       "wind_e": we + rng.normal(0, wind_noise, len(t)), "wind_d": wb[:, 2]})
    return df, y


def _wind_model(E=E_W):
    return IdentifiedModel(A=A_W, B=B_W, C=np.eye(2), D=np.zeros((2, 2)), states=["p", "r"],
                           inputs=["delta_lat", "delta_ped"], outputs=["p", "r"], E=E, E_source="gust-identified")


def test_verify_drives_the_model_by_the_measured_wind_like_lsim():
    df, y_true = _wind_flight()
    on = verify(_wind_model(), df, window_s=None, hold="linear", rate_hz=None)
    assert on.disturbances == ["u_wind", "v_wind", "w_wind"]
    assert any("measured body wind" in n for n in on.notes)
    # the prediction is the oracle's noise-free response (nuisance biases and x0 fitted, all near zero)
    err = np.sqrt(np.mean((on.y_hat - y_true) ** 2, axis=0)) / np.sqrt(np.mean(y_true ** 2, axis=0))
    assert np.all(err < 0.01), err
    off = verify(_wind_model(), df, window_s=None, hold="linear", rate_hz=None, wind=False)
    assert off.disturbances == [] and any("switched off" in n for n in off.notes)
    assert max(on.tic.values()) < 0.02 and off.tic["r"] > 10 * on.tic["r"], (on.tic, off.tic)
    # a wrong E' (10 % too weak in yaw) is visible in the TIC
    E_bad = E_W.copy()
    E_bad[1, 1] *= 0.9
    bad = verify(_wind_model(E_bad), df, window_s=None, hold="linear", rate_hz=None)
    assert bad.tic["r"] > 2 * on.tic["r"]


def test_verify_wind_needs_e_and_a_measured_wind():
    df, _ = _wind_flight(T=20.0)
    no_e = _wind_model()
    no_e.E = None
    res = verify(no_e, df, window_s=None, hold="linear", rate_hz=None)  # auto: a model without E' simulates controls
    assert res.disturbances == []
    with pytest.raises(IdentificationError, match="no disturbance matrix"):
        verify(no_e, df, window_s=None, wind=True)
    calm = df.drop(columns=["wind_n", "wind_e", "wind_d"])
    res = verify(_wind_model(), calm, window_s=None, hold="linear", rate_hz=None)
    assert res.disturbances == [] and any("logs no wind" in n for n in res.notes)
    with pytest.raises(IdentificationError, match="logs no wind"):
        verify(_wind_model(), calm, window_s=None, wind=True)
    with pytest.raises(IdentificationError, match="wind must be"):
        verify(_wind_model(), df, wind="yes")
