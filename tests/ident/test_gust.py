"""E' from gust-injection data: synthetic closed-loop lateral system with known E' (fixed seeds)."""

import numpy as np
import pandas as pd
import pytest

from heliid.errors import IdentificationError
from heliid.ident.gust import (
    NoWindMeasurementError,
    body_wind,
    fit_e_frequency,
    fit_e_time,
    identify_gust,
    relative_frobenius,
)
from heliid.ident.model_file import IdentifiedModel
from heliid.ident.time import simulate_linear

STATES = ["phi", "p", "b_s"]
INPUTS = ["delta_lat"]
OUTPUTS = ["phi", "p"]
A = np.array([[0.0, 1.0, 0.0], [0.0, -0.5, 300.0], [0.0, -1.0, -12.0]])
B = np.array([[0.0], [0.0], [60.0]])
E = np.zeros((3, 3))
E[1, 1] = -0.6   # roll moment per side wind (tail rotor, dihedral)
E[2, 1] = 0.08   # lateral speed flapping (rad/s per m/s)
E[2, 0] = 0.02
C = np.array([[1.0, 0, 0], [0, 1.0, 0]])
K = np.array([[0.8, 0.12, 0.0]])  # stabilizer: delta = -K x + excitation


def fan_wind(t, rng, on_off=((10, 30), (45, 60), (75, 95), (110, 125)), level=3.0):
    w = np.zeros_like(t)
    for a, b in on_off:
        ramp = 2.0
        up = (t >= a) & (t < a + ramp)
        w[up] = level * 0.5 * (1 - np.cos(np.pi * (t[up] - a) / ramp))
        w[(t >= a + ramp) & (t < b)] = level
        dn = (t >= b) & (t < b + ramp)
        w[dn] = level * 0.5 * (1 + np.cos(np.pi * (t[dn] - b) / ramp))
    # band-limited turbulence, 15 % of the level (sum of sines up to ~2 Hz)
    for f in np.geomspace(0.05, 2.0, 25):
        w += 0.15 * level / 5 * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) * (w > 0.1)
    return w


def _fan_test_inputs(seed, T):
    """(rng, dt, t, excitation, side and axial fan wind) shared by the synthetic gust flights below."""
    rng = np.random.default_rng(seed)
    dt = 0.01
    t = np.arange(0, T, dt)
    exc = sum(0.004 * np.sin(2 * np.pi * f * t + rng.uniform(0, 6)) for f in np.geomspace(0.1, 3, 12))
    v_w = fan_wind(t, rng)
    u_w = 0.5 * fan_wind(t + 7.0, rng, level=2.0)
    return rng, dt, t, exc, v_w, u_w


def gust_flight(seed, T=140.0, psi=0.0, wind_noise=0.05):
    rng, dt, t, exc, v_w, u_w = _fan_test_inputs(seed, T)
    wb = np.column_stack([u_w, v_w, np.zeros_like(t)])
    Acl = A - B @ K
    Bcl = np.hstack([B, E])
    x = simulate_linear(Acl, Bcl, np.eye(3), np.zeros((3, 4)), np.column_stack([exc, wb]), dt, hold="linear")
    u = (-x @ K.T)[:, 0] + exc + 0.01  # trim 0.01
    y = x[:, :2] + rng.normal(0, [0.0008, 0.004], (len(t), 2))
    # body wind -> NED at heading psi (level attitude): V_ned = Rz(psi) V_body
    c, s = np.cos(psi), np.sin(psi)
    wn, we = c * wb[:, 0] - s * wb[:, 1], s * wb[:, 0] + c * wb[:, 1]
    df = pd.DataFrame({"time": t, "phi": y[:, 0], "p": y[:, 1], "theta": 0.0, "psi": psi,
                       "delta_lat": u, "wind_n": wn + rng.normal(0, wind_noise, len(t)),
                       "wind_e": we + rng.normal(0, wind_noise, len(t)), "wind_d": 0.0})
    return df[::2].reset_index(drop=True)  # 50 Hz log


def model():
    return IdentifiedModel(A=A, B=B, C=C, D=np.zeros((2, 1)), states=STATES, inputs=INPUTS, outputs=OUTPUTS,
                           trim={"u": {"delta_lat": 0.01}})


FREE = [(1, 0), (1, 1), (2, 0), (2, 1)]


def test_body_wind_rotation():
    df = pd.DataFrame({"time": [0.0], "phi": [0.0], "theta": [0.0], "psi": [np.pi / 2],
                       "wind_n": [1.0], "wind_e": [0.0], "wind_d": [0.0]})
    out = body_wind(df)
    np.testing.assert_allclose(out[["u_wind", "v_wind", "w_wind"]].to_numpy()[0], [0, -1, 0], atol=1e-12)


@pytest.fixture(scope="module")
def flights():
    return [body_wind(gust_flight(s, psi=np.radians(273.5))) for s in (1, 2)]


def test_time_domain_e_recovered(flights):
    """Unfiltered signals, linear wind terms (prefilter_hz=None, second_order=False: the method before the
    default band and the second-order terms)."""
    tabs = [f.assign(delta_lat=f.delta_lat - 0.01) for f in flights]
    fit = fit_e_time(A, B, C, np.zeros((2, 1)), tabs, INPUTS, OUTPUTS, STATES, FREE, prefilter_hz=None,
                     second_order=False)
    est = np.array([fit.E[i, j] for i, j in FREE])
    tru = np.array([E[i, j] for i, j in FREE])
    crs = np.array([fit.cr[i, j] for i, j in FREE])
    assert np.all(np.abs(est - tru) < 3 * crs), (est, tru, crs)
    assert relative_frobenius(fit.E, E) < 0.05


@pytest.mark.parametrize("wind_noise", [0.0, 0.05])
def test_time_domain_e_recovered_in_the_default_band(wind_noise):
    """The default band (0.1 Hz high-pass). With an exact anemometer the estimate is within 3 CR of the truth.
    With 0.05 m/s of white anemometer noise it is attenuated (errors in the wind input, now against the
    turbulence alone: the fan steps' low frequencies are filtered out): measured E[p,v_wind] -0.581 against
    -0.600 (3.7 CR), 6.2 % overall, so only the accuracy of the driven entries is tested there."""
    fl = [body_wind(gust_flight(s, psi=np.radians(273.5), wind_noise=wind_noise)) for s in (1, 2)]
    tabs = [f.assign(delta_lat=f.delta_lat - 0.01) for f in fl]
    fit = fit_e_time(A, B, C, np.zeros((2, 1)), tabs, INPUTS, OUTPUTS, STATES, FREE)
    assert fit.details["prefilter_hz"] == [0.1, None]
    for e in [(1, 1), (2, 1)]:
        assert abs(fit.E[e] / E[e] - 1) < 0.05, (e, fit.E[e], E[e])
    if wind_noise == 0.0:
        for e in FREE:
            if not np.isnan(fit.cr[e]):
                assert abs(fit.E[e] - E[e]) < 3 * fit.cr[e], (e, fit.E[e], E[e], fit.cr[e])
        assert relative_frobenius(fit.E, E) < 0.05


def test_frequency_domain_e_recovered(flights):
    fit = fit_e_frequency(A, B, C, np.zeros((2, 1)), flights, INPUTS, OUTPUTS, STATES, FREE)
    est = np.array([fit.E[i, j] for i, j in FREE])
    tru = np.array([E[i, j] for i, j in FREE])
    assert relative_frobenius(fit.E, E) < 0.15, fit.E
    # The p-row and b_s-row entries are nearly collinear (correlation ~ -0.95: below the flapping break
    # frequency both act as E_p + (L_b / inv_tau) E_bs). The frequency method's split between them is
    # biased by a few % by the conditioned FRF's own high-frequency error, which its bounds do not carry
    # (measured: Mahalanobis distance ~70 on 4 entries), so only the accuracy is tested here; the
    # time-domain test checks the bounds.
    big = np.abs(tru) > 0.05
    assert np.all(np.abs(est[big] - tru[big]) < 0.15 * np.abs(tru[big]))


def test_identify_gust_end_to_end_and_holdout(flights):
    raw = [gust_flight(s, psi=np.radians(273.5)) for s in (1, 2)]
    res = identify_gust(model(), raw, holdout=gust_flight(3), free=FREE)
    assert set(res.fits) == {"frequency", "time"}
    for meth in ("frequency", "time"):
        assert res.holdout[meth].tic_mean < res.holdout["none"].tic_mean
    m2 = res.apply(model())
    assert m2.E_source == "gust-identified" and m2.E.shape == (3, 3)
    assert "gust" in m2.extra and m2.extra["gust"]["chosen"] == res.chosen


def test_missing_wind_is_a_clear_error():
    df = gust_flight(4, T=20).drop(columns=["wind_n", "wind_e", "wind_d"])
    with pytest.raises(NoWindMeasurementError, match="no wind measurement logged.*physical"):
        identify_gust(model(), [df])


# ------------------------------------------------------------------ pure feedback (no excitation of the controls)
def feedback_flight(seed, T=140.0):
    """The stabilizer feeds back the measured (noisy) phi and p; nothing else moves the control."""
    from scipy import signal

    rng = np.random.default_rng(seed)
    dt = 0.01
    t = np.arange(0, T, dt)
    wb = np.column_stack([0.5 * fan_wind(t + 7.0, rng, level=2.0), fan_wind(t, rng), np.zeros_like(t)])
    # sensor noise (5 Hz bandwidth) on phi and p, fed back through the stabilizer
    n = signal.filtfilt(*signal.butter(2, 2 * 5.0 * dt), rng.normal(0, [0.004, 0.02], (len(t), 2)), axis=0)
    Kc = K[:, :2]
    x = simulate_linear(A - B @ K, np.hstack([-B @ Kc, E]), np.eye(3), np.zeros((3, 5)), np.column_stack([n, wb]),
                        dt, hold="linear")
    y = x[:, :2] + n
    df = pd.DataFrame({"time": t, "phi": y[:, 0], "p": y[:, 1], "theta": 0.0, "psi": 0.0,
                       "delta_lat": -(y @ Kc.T)[:, 0], "wind_n": wb[:, 0] + rng.normal(0, 0.05, len(t)),
                       "wind_e": wb[:, 1] + rng.normal(0, 0.05, len(t)), "wind_d": rng.normal(0, 0.05, len(t))})
    return body_wind(df[::2].reset_index(drop=True))


@pytest.fixture(scope="module")
def feedback():
    return [feedback_flight(s) for s in (1, 2)]


def test_frequency_known_b_in_pure_feedback(feedback):
    """Controls driven only by the noisy outputs: the MISO conditioning cannot separate wind and controls (every
    entry not identified, measured), the known-B form with the measured wind as instrument recovers E'."""
    from heliid.ident.gust import wind_excitation

    ex = wind_excitation(feedback, INPUTS)
    assert not ex["w_wind"]["excited"]
    miso = fit_e_frequency(A, B, C, np.zeros((2, 1)), feedback, INPUTS, OUTPUTS, STATES, FREE, excitation=ex,
                           conditioning="miso")
    assert relative_frobenius(miso.E, E) > 0.5, miso.E  # measured: 100 % (all held as not identified)
    fit = fit_e_frequency(A, B, C, np.zeros((2, 1)), feedback, INPUTS, OUTPUTS, STATES, FREE, excitation=ex)
    assert fit.details["conditioning"] == "known_b"
    assert relative_frobenius(fit.E, E) < 0.10, fit.E  # measured 5.0 %
    for e in [(1, 1), (2, 1), (2, 0)]:  # the entries that matter, each within 10 %
        assert abs(fit.E[e] / E[e] - 1) < 0.10, (e, fit.E[e], E[e])


def test_remove_controls_against_lsim():
    """q = y - C (jwI - A)^-1 B e^(-jw tau) u: zero (away from the record's ends) on y = lsim(A, B, C, u(t - tau))."""
    from scipy import signal

    from heliid.ident.gust import remove_controls

    rng = np.random.default_rng(3)
    dt, tau = 0.02, 0.04
    t = np.arange(0, 60, dt)
    u = sum(0.01 * np.sin(2 * np.pi * f * t + rng.uniform(0, 6)) for f in np.geomspace(0.05, 3.0, 15))
    Acl = A - B @ K  # stable, so lsim from rest is the reference
    u_del = np.r_[np.zeros(2), u[:-2]]  # 2 samples = 0.04 s late
    _, y, _ = signal.lsim((Acl, B, C, np.zeros((2, 1))), u_del, t)
    df = pd.DataFrame({"time": t, "delta_lat": u, "phi": y[:, 0], "p": y[:, 1]})
    q = remove_controls([df], Acl, B, C, np.zeros((2, 1)), INPUTS, OUTPUTS, input_delay_s=[tau])[0]
    mid = slice(len(t) // 4, 3 * len(t) // 4)
    for o in OUTPUTS:
        r = signal.detrend(np.asarray(q["q_" + o])[mid])
        assert np.std(r) < 0.01 * np.std(y[mid, OUTPUTS.index(o)]), (o, np.std(r), np.std(y[mid]))


def test_with_actuators_matches_series_servo():
    """Augmented model's frequency response = C (jwI - A)^-1 B times the servo's wn^2/(s^2 + 2 zeta wn s + wn^2)
    (order 2) or wn/(s + wn) (order 1), per input: an independent closed form."""
    from heliid.ident.gust import actuator_response, with_actuators

    B2 = np.array([[0.0, 0.0], [0.0, 2.0], [60.0, 0.0]])
    inputs = ["delta_lat", "delta_col"]
    act = {"delta_lat": (38.0, 0.5, 2), "delta_col": (20.0, 0.0, 1)}
    Aa, Ba, Ca = with_actuators(A, B2, C, inputs, act)
    assert Aa.shape == (6, 6) and Ba.shape == (6, 2) and Ca.shape == (2, 6)
    for w in (0.3, 3.0, 30.0):
        s = 1j * w
        ref = C @ np.linalg.solve(s * np.eye(3) - A, B2) * np.array([38.0**2 / (s**2 + 38.0 * s + 38.0**2),
                                                                   20.0 / (s + 20.0)])
        got = Ca @ np.linalg.solve(s * np.eye(6) - Aa, Ba)
        np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(actuator_response(np.array([w]), inputs, act)[0], ref[0] / (
            C @ np.linalg.solve(s * np.eye(3) - A, B2))[0], rtol=1e-10)
    assert with_actuators(A, B2, C, inputs, None)[0].shape == (3, 3)
    assert with_actuators(A, B2, C, inputs, {})[0].shape == (3, 3)


def test_known_servo_recovered_in_both_methods():
    """Data from a plant with a 2nd-order servo on the control (open loop, multisine on the control): both
    methods, told the servo, recover E'; the frequency method without it is worse."""
    from heliid.ident.gust import fit_e_time, wind_excitation, with_actuators

    act = {"delta_lat": (20.0, 0.5, 2)}
    Aa, Ba, _ = with_actuators(A, B, np.eye(3), INPUTS, act)
    rng = np.random.default_rng(5)
    dt = 0.01
    t = np.arange(0, 140.0, dt)
    u = sum(0.004 * np.sin(2 * np.pi * f * t + rng.uniform(0, 6)) for f in np.geomspace(0.1, 3, 12))
    wb = np.column_stack([0.5 * fan_wind(t + 7.0, rng, level=2.0), fan_wind(t, rng), np.zeros_like(t)])
    Ea = np.vstack([E, np.zeros((2, 3))])
    x = simulate_linear(Aa, np.hstack([Ba, Ea]), np.eye(5), np.zeros((5, 4)), np.column_stack([u, wb]), dt,
                        hold="linear")
    y = x[:, :2] + rng.normal(0, [0.0008, 0.004], (len(t), 2))
    # open loop, phi drifts (integrator): the body wind is given directly (no rotation by the drifting angle)
    df = pd.DataFrame({"time": t, "phi": y[:, 0], "p": y[:, 1], "delta_lat": u,
                       "u_wind": wb[:, 0] + rng.normal(0, 0.05, len(t)),
                       "v_wind": wb[:, 1] + rng.normal(0, 0.05, len(t)), "w_wind": rng.normal(0, 0.05, len(t))})
    fl = [df[::2].reset_index(drop=True)]
    ex = wind_excitation(fl, INPUTS)
    errs = {}
    for name, fun in (("frequency", fit_e_frequency), ("time", fit_e_time)):
        for a in (None, act):
            f = fun(A, B, C, np.zeros((2, 1)), fl, INPUTS, OUTPUTS, STATES, FREE, excitation=ex, actuators=a)
            errs[name, a is not None] = relative_frobenius(f.E, E)
    assert errs["frequency", True] < 0.10 and errs["time", True] < 0.05, errs
    assert errs["frequency", False] > errs["frequency", True], errs  # the servo matters to the fit


# ------------------------------------------------------------------ prefilter (the time method's fit band)
def offset_flight(seed, k_offset, tau_offset_s=60.0, T=140.0):
    """The closed-loop lateral system simulated with scipy's lsim (independent of heliid), plus a slow nonlinear
    roll moment ``k_offset * lowpass_60s(v_wind^2)`` (rad/s^2): a quasi-static offset that the linear E' does
    not describe. The logged wind is the true body wind plus 0.05 m/s of white anemometer noise."""
    from scipy import signal

    rng, dt, t, exc, v_w, u_w = _fan_test_inputs(seed, T)
    offset = k_offset * signal.lsim(([1.0], [tau_offset_s, 1.0]), v_w ** 2, t)[1]
    Bcl = np.hstack([B, E, np.array([[0.0], [1.0], [0.0]])])  # [control, wind (3), offset into p']
    _, _, x = signal.lsim((A - B @ K, Bcl, np.eye(3), np.zeros((3, 5))),
                          np.column_stack([exc, u_w, v_w, np.zeros_like(t), offset]), t)
    u = (-x @ K.T)[:, 0] + exc
    y = x[:, :2] + rng.normal(0, [0.0008, 0.004], (len(t), 2))
    df = pd.DataFrame({"time": t, "phi": y[:, 0], "p": y[:, 1], "theta": 0.0, "psi": 0.0, "delta_lat": u,
                       "wind_n": u_w + rng.normal(0, 0.05, len(t)), "wind_e": v_w + rng.normal(0, 0.05, len(t)),
                       "wind_d": rng.normal(0, 0.05, len(t))})
    return body_wind(df[::2].reset_index(drop=True))


def _fit_prefiltered(fl, prefilter_hz):
    from heliid.ident.gust import wind_excitation

    return fit_e_time(A, B, C, np.zeros((2, 1)), fl, INPUTS, OUTPUTS, STATES, FREE,
                      excitation=wind_excitation(fl, INPUTS), prefilter_hz=prefilter_hz)


BIG = [(1, 1), (2, 1)]  # E[p,v_wind], E[b_s,v_wind]: the entries the side fan drives


def test_prefilter_removes_a_slow_nonlinear_offset():
    """Unfiltered, output error reads the slow offset as wind response (measured 18.5 %); through a 0.2 Hz
    high-pass on controls, wind and outputs alike, the same data give E' back (measured 0.1 %)."""
    fl = [offset_flight(s, 0.1) for s in (1, 2)]
    raw = _fit_prefiltered(fl, None)
    assert relative_frobenius(raw.E, E) > 0.10, raw.E
    fit = _fit_prefiltered(fl, (0.2, None))
    assert fit.details["prefilter_hz"] == [0.2, None]
    assert relative_frobenius(fit.E, E) < 0.03, fit.E
    for e in BIG:
        assert abs(fit.E[e] - E[e]) < 3 * fit.cr[e], (e, fit.E[e], E[e], fit.cr[e])


def test_prefilter_default_keeps_a_linear_system_unbiased():
    """No offset: the default band (0.1 Hz high-pass) identifies the same E' as the unfiltered fit, within its
    bounds (a filter applied to inputs and outputs alike leaves a linear model's relation unchanged)."""
    from heliid.ident.gust import PREFILTER_HZ

    fl = [offset_flight(s, 0.0) for s in (1, 2)]
    fit = _fit_prefiltered(fl, PREFILTER_HZ)
    assert fit.details["prefilter_hz"] == [0.1, None]
    assert relative_frobenius(fit.E, E) < 0.05, fit.E
    for e in BIG:
        assert abs(fit.E[e] - E[e]) < 3 * fit.cr[e], (e, fit.E[e], E[e], fit.cr[e])


def test_prefilter_commutes_with_the_model():
    """Filtered output of lsim(u) equals lsim of the filtered input, away from the edges the prefilter trims."""
    from scipy import signal

    from heliid.ident.gust import prefilter

    rng = np.random.default_rng(4)
    t = np.arange(0, 80, 0.02)
    u = sum(0.01 * np.sin(2 * np.pi * f * t + rng.uniform(0, 6)) for f in np.geomspace(0.02, 3.0, 15)) + 0.003 * t
    Acl = A - B @ K
    _, y, _ = signal.lsim((Acl, B, C, np.zeros((2, 1))), u, t)
    df = pd.DataFrame({"time": t, "delta_lat": u, "phi": y[:, 0], "p": y[:, 1]})
    f = prefilter([df], ["delta_lat", "phi", "p"], (0.1, 2.0))[0]
    assert len(f) == len(df) - 2 * int(round(20.0 / 0.02))  # 2 / 0.1 Hz trimmed at each end
    _, yf, _ = signal.lsim((Acl, B, C, np.zeros((2, 1))), np.asarray(f["delta_lat"]), np.asarray(f["time"]) - 20.0)
    mid = slice(len(f) // 4, len(f))  # lsim starts from rest: its own transient decays first
    for j, o in enumerate(OUTPUTS):
        ref = np.asarray(f[o])[mid]
        assert np.std(yf[mid, j] - ref) < 0.02 * np.std(ref), (o, np.std(yf[mid, j] - ref), np.std(ref))


@pytest.mark.parametrize("bad", [(0.0, None), (2.0, 1.0), (0.1, 30.0), (1, 2, 3), -1.0])
def test_prefilter_bad_band_is_one_line_error(bad):
    from heliid.errors import IdentificationError
    from heliid.ident.gust import prefilter

    df = pd.DataFrame({"time": np.arange(0, 100, 0.02), "x": 0.0})
    with pytest.raises(IdentificationError):
        prefilter([df], ["x"], bad)


def _quadratic_gust_flight(seed, T=150.0, offset=0.0, wind_noise=0.05, turbulence=0.3):
    """The synthetic closed loop with a curved wind response, p' = ... + E[p,v] v + K2 v^2 (known truth):
    the fan steps 0 <-> 3 m/s on top of a steady side wind ``offset`` (m/s), so a linear fit sees the slope
    at the flight's mean wind, not at zero wind."""
    rng, dt, t, exc, v_w, u_w = _fan_test_inputs(seed, T)
    v_w = v_w + offset + turbulence * sum(np.sin(2 * np.pi * f * t + rng.uniform(0, 6))
                                          for f in np.geomspace(0.05, 1.5, 8))
    wb = np.column_stack([u_w, v_w, np.zeros_like(t)])
    Acl = A - B @ K
    Bcl = np.hstack([B, E, K2_COLUMN])
    x = simulate_linear(Acl, Bcl, np.eye(3), np.zeros((3, 5)), np.column_stack([exc, wb, v_w ** 2]), dt,
                        hold="linear")
    u = (-x @ K.T)[:, 0] + exc
    y = x[:, :2] + rng.normal(0, [0.0008, 0.004], (len(t), 2))
    df = pd.DataFrame({"time": t, "phi": y[:, 0], "p": y[:, 1], "theta": 0.0, "psi": 0.0, "delta_lat": u,
                       "wind_n": wb[:, 0] + rng.normal(0, wind_noise, len(t)),
                       "wind_e": wb[:, 1] + rng.normal(0, wind_noise, len(t)), "wind_d": 0.0})
    return body_wind(df[::2].reset_index(drop=True))


K2_COLUMN = np.array([[0.0], [-0.05], [0.0]])  # p' gains -0.05 v^2: the slope is -0.6 at 0, -0.75 at 1.5 m/s


def test_second_order_terms_give_the_slope_at_zero_wind():
    """A curved wind response flown around a mean side wind of 1 m/s: the linear fit's E[p,v_wind] is the slope
    at the visited winds (about -0.6 - 2 * 0.05 * 2 = -0.8), the default (second-order terms) the slope at zero
    wind within 3 CR, and K2 itself is recovered."""
    fl = [_quadratic_gust_flight(s, offset=1.0) for s in (3, 4)]
    lin = fit_e_time(A, B, C, np.zeros((2, 1)), fl, INPUTS, OUTPUTS, STATES, FREE, second_order=False)
    fit = fit_e_time(A, B, C, np.zeros((2, 1)), fl, INPUTS, OUTPUTS, STATES, FREE)
    assert lin.E[1, 1] < -0.7  # the bias the terms remove
    assert abs(fit.E[1, 1] - E[1, 1]) < 3 * fit.cr[1, 1] and abs(fit.E[1, 1] / E[1, 1] - 1) < 0.05, \
        (fit.E[1, 1], fit.cr[1, 1])
    kept = fit.details["second_order"]["kept"]
    # K2 within 5 % (not 3 CR: the 0.05 m/s anemometer noise attenuates it, measured -0.0490, 4.8 CR)
    assert abs(kept["E[p,v_wind^2]"]["value"] / K2_COLUMN[1, 0] - 1) < 0.05, kept
    # overall: 6.5 % against the linear fit's 17 %. Not below 5 %: the u fan's 0/1 m/s plateaus make u_wind and
    # u_wind^2 nearly collinear (correlation 0.89 after the prefilter), and E[p,u_wind] (truth 0) trades with
    # E[p,u_wind^2] (measured -0.038 and +0.016): curvature needs wind variation at more than two levels
    assert relative_frobenius(fit.E, E) < 0.5 * relative_frobenius(lin.E, E)
    # the terms regressed: squares of the excited components, in the measured rows with a free entry (p; b_s
    # is not measured, phi has no free entry)
    assert set(fit.details["second_order"]["candidates"]) == {"E[p,u_wind^2]", "E[p,v_wind^2]"}
    # named terms (products included) are accepted, unknown names are one-line errors
    only = fit_e_time(A, B, C, np.zeros((2, 1)), fl, INPUTS, OUTPUTS, STATES, FREE, second_order=["u_wind*v_wind"])
    assert only.details["second_order"]["terms"] == ["u_wind*v_wind"]
    with pytest.raises(IdentificationError, match="unknown second-order wind term"):
        fit_e_time(A, B, C, np.zeros((2, 1)), fl, INPUTS, OUTPUTS, STATES, FREE, second_order=["v^2"])


def test_frequency_second_order_terms_and_the_collinearity_check():
    """The frequency method with the squared wind as one more disturbance and instrument: E' at zero wind on
    a curved response (turbulence at every fan level), and the squares dropped, not fitted, where the fan's
    two levels make v_wind^2 a rescaled v_wind (variance inflation above VIF_MAX)."""
    fl = [_quadratic_gust_flight(s, offset=1.0, turbulence=0.6) for s in (3, 4)]
    lin = fit_e_frequency(A, B, C, np.zeros((2, 1)), fl, INPUTS, OUTPUTS, STATES, FREE, second_order=False)
    fit = fit_e_frequency(A, B, C, np.zeros((2, 1)), fl, INPUTS, OUTPUTS, STATES, FREE)
    assert relative_frobenius(lin.E, E) > 0.3  # the mean slope over the winds visited (measured 98 %)
    assert relative_frobenius(fit.E, E) < 0.05, fit.E  # measured 1.8 %
    assert abs(fit.E[1, 1] - E[1, 1]) < 3 * fit.cr[1, 1], (fit.E[1, 1], fit.cr[1, 1])
    kept = fit.details["second_order"]["kept"]
    assert abs(kept["E[p,v_wind^2]"]["value"] / K2_COLUMN[1, 0] - 1) < 0.05, kept
    # the u fan has two levels and no turbulence of its own: u_wind^2 is collinear and is not an instrument
    assert fit.details["second_order"]["vif"]["u_wind^2"] > 10 and "E[*,u_wind^2]" in fit.details["second_order"][
        "dropped"]
    # less turbulence: v_wind^2 collinear too, so the fit is the linear one
    weak = [_quadratic_gust_flight(s, offset=1.0, turbulence=0.3) for s in (3, 4)]
    f2 = fit_e_frequency(A, B, C, np.zeros((2, 1)), weak, INPUTS, OUTPUTS, STATES, FREE)
    assert f2.details["second_order"]["terms"] == [] and f2.details["second_order"]["vif"]["v_wind^2"] > 10
    np.testing.assert_allclose(f2.E, fit_e_frequency(A, B, C, np.zeros((2, 1)), weak, INPUTS, OUTPUTS, STATES, FREE,
                                                     second_order=False).E)
