"""FRF estimation against independent oracles: scipy.signal.csd/coherence, known linear systems."""

import warnings

import numpy as np
import pandas as pd
import pytest
from scipy import signal

from heliid.errors import DataQualityWarning, IdentificationError
from heliid.ident.frf import FRF, _effective_averages, compute_frfs, load_frf, window_lengths


def _df(t, **cols):
    return pd.DataFrame({"time": t, **cols})


def _lowpass_system(u, dt, wn=6.0, zeta=0.4):
    """y = wn^2/(s^2 + 2 zeta wn s + wn^2) u, discretised with the bilinear transform (prewarped at wn)."""
    b, a = signal.bilinear([wn**2], [1, 2 * zeta * wn, wn**2], fs=1 / dt)
    return signal.lfilter(b, a, u)


def test_window_rules():
    T = window_lengths([120.0, 120.0, 120.0], w_max_rad_s=30.0, n=5)
    assert len(T) == 5
    assert T[-1] == pytest.approx(min(120 / 2, 360 / 5))
    assert T[0] == pytest.approx(20 * 2 * np.pi / 30.0)
    assert np.all(np.diff(T) > 0)
    with pytest.raises(IdentificationError, match="too short"):
        window_lengths([10.0], w_max_rad_s=5.0)


def test_matches_scipy_csd_on_fft_bins():
    """On the FFT bins of one window length, our spectra equal scipy.signal.csd with the same window."""
    rng = np.random.default_rng(1)
    dt = 0.05  # 20 Hz: no decimation for w_max = 0.8 * Nyquist / 5 ...
    n = 4000
    u = rng.standard_normal(n)
    y = _lowpass_system(u, dt) + 0.3 * rng.standard_normal(n)
    t = np.arange(n) * dt
    L = 400
    T_w = L * dt
    bins = np.arange(3, 80)
    w = 2 * np.pi * bins / T_w
    frf = compute_frfs(_df(t, u=u, y=y), ["u"], ["y"], w_min_rad_s=w[0], w_max_rad_s=w[-1], n_freq=len(w),
                       windows_s=[T_w], precision="double")
    fast = compute_frfs(_df(t, u=u, y=y), ["u"], ["y"], w_min_rad_s=w[0], w_max_rad_s=w[-1], n_freq=len(w),
                        windows_s=[T_w])  # float32 product: its documented ~1e-5 relative precision
    np.testing.assert_allclose(fast.response, frf.response, rtol=1e-5)
    np.testing.assert_allclose(fast.coherence, frf.coherence, rtol=1e-5)
    assert frf.meta["decimated_sample_time_s"] == pytest.approx(dt)  # fs/(5 f_max) < 2: no decimation
    win = np.hanning(L + 2)[1:-1]
    ud, yd = signal.detrend(u, type="constant"), signal.detrend(y, type="constant")
    f, gxy = signal.csd(ud, yd, fs=1 / dt, window=win, noverlap=L - int(round(0.2 * L)), detrend="constant")
    _, gxx = signal.welch(ud, fs=1 / dt, window=win, noverlap=L - int(round(0.2 * L)), detrend="constant")
    _, coh = signal.coherence(ud, yd, fs=1 / dt, window=win, noverlap=L - int(round(0.2 * L)), detrend="constant")
    # our grid is geometric; compare at the grid points that coincide with FFT bins
    wg = frf.freq_rad_s
    for k in (0, len(wg) // 2, len(wg) - 1):
        b = int(round(wg[k] * T_w / (2 * np.pi)))
        if abs(wg[k] * T_w / (2 * np.pi) - b) > 1e-6:
            continue
        H_ref = gxy[b] / gxx[b]
        assert frf.response[k, 0, 0] == pytest.approx(H_ref, rel=1e-9)
        assert frf.coherence[k, 0, 0] == pytest.approx(coh[b], rel=1e-9)
        assert frf.gxx[k, 0] == pytest.approx(gxx[b], rel=1e-9)


def test_recovers_known_system_with_decimation_and_gaps():
    rng = np.random.default_rng(2)
    dt = 0.005
    n = 60000
    u = signal.lfilter([1.0], [1, -0.9], rng.standard_normal(n))
    y = _lowpass_system(u, dt) + 0.05 * rng.standard_normal(n)
    t = np.arange(n) * dt
    t[n // 2:] += 7.0  # a gap in the middle: windows must not straddle it
    frf = compute_frfs(_df(t, u=u, y=y), ["u"], ["y"], w_max_rad_s=30.0)
    assert frf.meta["decimated_sample_time_s"] > dt
    assert len(frf.meta["record_lengths_s"]) == 2
    b, a = signal.bilinear([36.0], [1, 4.8, 36.0], fs=1 / dt)
    _, Htrue = signal.freqz(b, a, worN=frf.freq_rad_s * dt)
    good = frf.coherence[:, 0, 0] > 0.9
    assert good.sum() > 80
    err = np.abs(frf.response[good, 0, 0] / Htrue[good] - 1)
    assert np.max(err) < 0.05
    # random error is a sensible 1-sigma: most points within 3 eps
    assert np.mean(err < 3 * np.maximum(frf.random_error[good, 0, 0], 1e-3)) > 0.9


def test_conditioning_separates_correlated_inputs():
    """Two partly correlated inputs: conditioned FRFs recover both paths; SISO estimates do not."""
    rng = np.random.default_rng(3)
    dt = 0.02
    n = 30000
    a = rng.standard_normal(n)
    b = 0.8 * a + 0.6 * rng.standard_normal(n)  # correlated with a
    y = _lowpass_system(a, dt, 4.0, 0.5) - 2.0 * _lowpass_system(b, dt, 8.0, 0.3) + 0.05 * rng.standard_normal(n)
    t = np.arange(n) * dt
    frf = compute_frfs(_df(t, a=a, b=b, y=y), ["a", "b"], ["y"], w_max_rad_s=20.0)
    w = frf.freq_rad_s
    ba = signal.bilinear([16.0], [1, 4.0, 16.0], fs=1 / dt)
    bb = signal.bilinear([64.0], [1, 4.8, 64.0], fs=1 / dt)
    Ha = signal.freqz(*ba, worN=w * dt)[1]
    Hb = -2 * signal.freqz(*bb, worN=w * dt)[1]
    m = w < 4
    assert np.max(np.abs(frf.response[m, 0, 0] / Ha[m] - 1)) < 0.05
    assert np.max(np.abs(frf.response[m, 0, 1] / Hb[m] - 1)) < 0.05
    assert np.all(frf.multiple_coherence[m, 0] > 0.95)
    # everywhere: errors consistent with the reported random error (1 sigma)
    for k, H in ((0, Ha), (1, Hb)):
        err = np.abs(frf.response[:, 0, k] / H - 1)
        assert np.mean(err < 3 * frf.random_error[:, 0, k]) > 0.9
    siso = compute_frfs(_df(t, a=a, b=b, y=y), ["a"], ["y"], w_max_rad_s=20.0)
    assert np.max(np.abs(siso.response[m, 0, 0] / Ha[m] - 1)) > 0.5


def test_effective_averages_overlap():
    # non-overlapped windows are independent; 80 % overlap gives fewer independent averages than windows
    assert _effective_averages(10, 100, 100) == pytest.approx(10.0)
    n_eff = _effective_averages(46, 100, 20)
    assert 8.0 < n_eff < 46.0


def test_diagnostics():
    rng = np.random.default_rng(4)
    dt = 0.01
    t = np.arange(6000) * dt
    u = rng.standard_normal(6000)
    y = np.convolve(u, np.ones(5) / 5, mode="same")
    with pytest.raises(IdentificationError, match="never excited"):
        compute_frfs(_df(t, u=np.zeros(6000), y=y), ["u"], ["y"], w_max_rad_s=20.0)
    with pytest.raises(IdentificationError, match="too short"):
        compute_frfs(_df(t, u=u, y=y), ["u"], ["y"], w_min_rad_s=0.05, w_max_rad_s=20.0)
    with pytest.raises(IdentificationError, match="averages"):
        compute_frfs(_df(t, u=u, y=y), ["u"], ["y"], w_max_rad_s=20.0, windows_s=[30.0])
    with pytest.warns(DataQualityWarning, match="coherence below"):
        compute_frfs(_df(t, u=u, y=rng.standard_normal(6000)), ["u"], ["y"], w_max_rad_s=20.0)
    with pytest.raises(IdentificationError, match="lacks channel"):
        compute_frfs(_df(t, u=u), ["u"], ["y"], w_max_rad_s=20.0)


def test_save_load_and_frd(tmp_path):
    rng = np.random.default_rng(5)
    dt = 0.01
    t = np.arange(6000) * dt
    u = rng.standard_normal(6000)
    y = _lowpass_system(u, dt)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        frf = compute_frfs(_df(t, u=u, y=y), ["u"], ["y"], w_max_rad_s=20.0)
    for name in ("f.json", "f.npz"):
        frf.save(tmp_path / name)
        back = load_frf(tmp_path / name)
        assert isinstance(back, FRF)
        np.testing.assert_allclose(back.response, frf.response)
        np.testing.assert_allclose(back.coherence, frf.coherence)
        assert back.inputs == ["u"] and back.outputs == ["y"]
    frd = frf.to_frd("y", "u")
    np.testing.assert_allclose(np.asarray(frd.omega), frf.freq_rad_s)
    resp = frd(1j * frf.freq_rad_s[10])
    assert complex(np.squeeze(resp)) == pytest.approx(frf.response[10, 0, 0])
    p = frf.pair("y", "u")
    assert p["magnitude_db"][10] == pytest.approx(20 * np.log10(abs(frf.response[10, 0, 0])))


# ------------------------------------------------------------------------ instrument (joint input-output) estimate
def _closed_loop_2x2(n=120_000, dt=0.01, noise=0.05, seed=4):
    """An independent closed-loop simulation: a 2-input 2-output discrete plant (ZOH of two coupled first-order
    lags), measured with sensor noise, under a proportional controller u = r - K y_meas (one-sample delay).
    Returns the records and the exact discrete-time plant response u -> y_meas on a grid (the oracle)."""
    A = np.array([[-2.0, 0.5], [0.3, -1.0]])
    B = np.array([[5.0, 1.0], [-0.5, 3.0]])
    Ad, Bd, *_ = signal.cont2discrete((A, B, np.eye(2), np.zeros((2, 2))), dt, method="zoh")
    K = np.array([[1.5, 0.2], [0.0, 2.0]])
    rng = np.random.default_rng(seed)
    # excitation: band-limited noise per axis (independent), the sensor noise white
    b, a = signal.butter(2, 2.0 * dt * 2)  # ~2 Hz corner (12.6 rad/s)
    r = signal.lfilter(b, a, rng.standard_normal((n, 2)), axis=0) * 0.3
    nz = noise * rng.standard_normal((n, 2))
    x = np.zeros(2)
    u = np.zeros((n, 2))
    ym = np.zeros((n, 2))
    for k in range(n):
        ym[k] = x + nz[k]
        u[k] = r[k] - K @ (ym[k - 1] if k else np.zeros(2))
        x = Ad @ x + Bd @ u[k]
    t = np.arange(n) * dt
    df = pd.DataFrame({"time": t, "u1": u[:, 0], "u2": u[:, 1], "r1": r[:, 0], "r2": r[:, 1],
                       "y1": ym[:, 0], "y2": ym[:, 1]})

    def truth(w):  # y[k] = (zI - Ad)^-1 Bd u[k-1] ... x[k+1] = Ad x[k] + Bd u[k], y = x: z^-1 (I - z^-1 Ad)^-1 Bd
        z = np.exp(1j * w * dt)
        return np.stack([np.linalg.solve(zk * np.eye(2) - Ad, Bd) for zk in z])  # [f, out, in]

    return df, truth


def test_instrument_estimate_is_unbiased_in_closed_loop_where_h1_is_not():
    df, truth = _closed_loop_2x2()
    kw = dict(w_min_rad_s=0.5, w_max_rad_s=20.0, n_freq=40, precision="double")
    h1 = compute_frfs(df, ["u1", "u2"], ["y1", "y2"], **kw)
    iv = compute_frfs(df, ["u1", "u2"], ["y1", "y2"], instruments=["r1", "r2"], **kw)
    assert iv.meta["estimator"] == "instrument" and h1.meta["estimator"] == "H1"
    T = truth(iv.freq_rad_s)
    e_h1 = np.log(h1.response / T)
    e_iv = np.log(iv.response / T)
    for j in range(2):
        # H1 is biased by the feedback of the sensor noise (towards -K^-1) on the direct pairs: by more than
        # 1 dB somewhere and by several of its own random errors, although its coherence stays high
        assert np.max(np.abs(e_h1[:, j, j].real)) * 8.686 > 1.0
        assert np.median(np.abs(e_h1[:, j, j]) / h1.random_error[:, j, j]) > 3.0
        assert np.median(h1.coherence[:, j, j]) > 0.8
        # the instrument estimate: within its random error (a consistent eps: the median error ~1 eps, all in 3)
        z = np.abs(e_iv[:, j, j]) / iv.random_error[:, j, j]
        assert np.median(z) < 1.5, np.median(z)
        assert np.mean(z < 3.0) >= 0.9
        good = iv.coherence[:, j, j] >= 0.6
        assert good.sum() > 30
        assert np.max(np.abs(e_iv[good, j, j].real)) * 8.686 < 1.0
    assert np.all(iv.coherence > 0) and np.all(iv.coherence <= 1)
    assert np.all((iv.multiple_coherence >= 0) & (iv.multiple_coherence <= 1))


def test_instrument_estimate_equals_h1_in_open_loop():
    """With the excitation as the input itself (open loop, no feedback) both estimators are the same numbers;
    with the input a filtered excitation plus an independent disturbance they agree within random error."""
    rng = np.random.default_rng(9)
    dt, n = 0.02, 30_000
    u = signal.lfilter([1.0], [1, -0.9], rng.standard_normal(n))
    y = _lowpass_system(u, dt) + 0.2 * rng.standard_normal(n)
    t = np.arange(n) * dt
    df = _df(t, u=u, r=u.copy(), y=y)
    kw = dict(w_min_rad_s=0.5, w_max_rad_s=20.0, n_freq=50, precision="double")
    h1 = compute_frfs(df, ["u"], ["y"], **kw)
    iv = compute_frfs(df, ["u"], ["y"], instruments=["r"], **kw)
    np.testing.assert_allclose(iv.response, h1.response, rtol=1e-9)
    np.testing.assert_allclose(iv.coherence, h1.coherence, rtol=1e-9)
    np.testing.assert_allclose(iv.random_error, h1.random_error, rtol=1e-9)
    np.testing.assert_allclose(iv.multiple_coherence, h1.multiple_coherence, rtol=1e-9, atol=1e-12)
    # MISO: two inputs, each its own instrument
    u2 = signal.lfilter([1.0], [1, -0.5], rng.standard_normal(n))
    df2 = _df(t, u=u, u2=u2, r=u.copy(), r2=u2.copy(), y=y + 0.5 * _lowpass_system(u2, dt, wn=3.0))
    h1 = compute_frfs(df2, ["u", "u2"], ["y"], **kw)
    iv = compute_frfs(df2, ["u", "u2"], ["y"], instruments=["r", "r2"], **kw)
    np.testing.assert_allclose(iv.response, h1.response, rtol=1e-8)
    np.testing.assert_allclose(iv.coherence, h1.coherence, rtol=1e-8)
    # open loop, input = excitation through an actuator lag plus an independent input disturbance
    b, a = signal.butter(1, 8.0 * dt)
    ua = signal.lfilter(b, a, u) + 0.1 * rng.standard_normal(n)
    df3 = _df(t, u=ua, r=u, y=_lowpass_system(ua, dt) + 0.2 * rng.standard_normal(n))
    h1 = compute_frfs(df3, ["u"], ["y"], **kw)
    iv = compute_frfs(df3, ["u"], ["y"], instruments=["r"], **kw)
    d = np.abs(np.log(iv.response / h1.response))[:, 0, 0]
    assert np.all(d < 4 * np.hypot(iv.random_error, h1.random_error)[:, 0, 0])


def test_instrument_errors():
    rng = np.random.default_rng(2)
    n, dt = 6000, 0.02
    u = rng.standard_normal(n)
    t = np.arange(n) * dt
    df = _df(t, u=u, u2=rng.standard_normal(n), r=u.copy(), flat=np.zeros(n), y=_lowpass_system(u, dt))
    with pytest.raises(IdentificationError, match="one instrument per input"):
        compute_frfs(df, ["u", "u2"], ["y"], instruments=["r"], w_max_rad_s=10.0)
    with pytest.raises(IdentificationError, match="instrument flat was never excited"):
        compute_frfs(df, ["u"], ["y"], instruments=["flat"], w_max_rad_s=10.0)
    with pytest.raises(IdentificationError, match="lacks channel"):
        compute_frfs(df, ["u"], ["y"], instruments=["nope"], w_max_rad_s=10.0)
    with pytest.raises(IdentificationError, match="instrument cross-spectral matrix singular"):
        compute_frfs(df, ["u", "u2"], ["y"], instruments=["r", "r"], w_max_rad_s=10.0, precision="double")


def test_composite_weights_are_inverse_absolute_variance():
    """Monte Carlo with known truth H = 1: five window lengths estimate it with circular complex noise of
    known absolute spread, and each window's normalized random error behaves like the estimator's,
    eps = sigma / |H_hat| (it falls as the window's own estimate comes out larger). The composite with
    :func:`composite_weights` (1 / (eps^2 |H_hat|^2)) has no magnitude bias; weighting by 1 / eps^2 alone, the
    former rule, leans toward whichever window came out larger (+1.8 % here)."""
    from heliid.ident.frf import composite_weights

    rng = np.random.default_rng(3)
    n = 40000
    w = np.full(n, 10.0)
    sigmas = [0.10, 0.14, 0.18, 0.22, 0.26]
    windows = []
    for k, sg in enumerate(sigmas):
        H = (1.0 + sg / np.sqrt(2) * (rng.standard_normal(n) + 1j * rng.standard_normal(n)))[:, None, None]
        windows.append({"T": 10.0 * (k + 1), "H": H, "eps": sg / np.abs(H), "usable": np.ones(n, bool)})

    def composite(wts):
        return sum(wt * p["H"] for wt, p in zip(wts, windows)) / wts.sum(axis=0)

    c = composite(composite_weights(windows, w)).ravel()
    se = np.std(np.log(np.abs(c))) / np.sqrt(n)
    assert abs(np.mean(np.log(np.abs(c)))) < 4 * se, (np.mean(np.log(np.abs(c))), se)
    assert abs(np.mean(np.angle(c))) < 4 * np.std(np.angle(c)) / np.sqrt(n)
    relative = np.stack([np.broadcast_to(1.0 / p["eps"] ** 2, p["H"].shape) for p in windows])
    bias_rel = np.mean(np.log(np.abs(composite(relative).ravel())))
    assert bias_rel > 20 * se, (bias_rel, se)  # the former rule: biased high, the check can fail


def test_bode_plot_shades_what_the_fit_does_not_use():
    """plot_frf_pair(fit_range=...) shades the frequencies outside the pair's fit range on all three panels
    and says why in the legend (heliid identify --plots passes the structure's validity floor)."""
    from heliid.ident.plots import plot_frf_pair

    w = np.geomspace(0.5, 30.0, 60)
    H = (1.0 / (1j * w + 2.0))[:, None, None]
    frf = FRF(w, H, np.full(H.shape, 0.9), np.full(H.shape, 0.05), ["delta_lat"], ["p"])
    fig = plot_frf_pair(frf, "p", "delta_lat", fit=H[:, 0, 0], fit_range=(4.3, 28.0),
                        fit_range_note="structure valid from 4.3 rad/s")
    am, ap, ac = fig.axes[:3]
    for ax in (am, ap, ac):
        spans = sorted(tuple(np.round(p.get_x() + np.array([0.0, p.get_width()]), 6)) for p in ax.patches)
        assert spans == [(0.5, 4.3), (28.0, 30.0)], spans
    labels = [t.get_text() for t in am.get_legend().get_texts()]
    assert labels[0] == "not fitted (fit 4.3-28 rad/s; structure valid from 4.3 rad/s)", labels
    full = plot_frf_pair(frf, "p", "delta_lat", fit_range=(0.5, 30.0))  # the whole grid fitted: nothing shaded
    assert all(not ax.patches for ax in full.axes[:3])
