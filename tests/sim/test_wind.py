"""Wind fields: Dryden spectra against MIL-F-8785C's analytical PSD, gust shapes, fan turbulence."""

import math

import numpy as np
import pytest
from scipy import signal

from heliid.errors import ParameterError
from heliid.sim import wind as W


def test_dryden_scales_follow_mil_f_8785c_low_altitude():
    s = W.dryden_scales(height_m=30 * 0.3048, w20_m_s=7.7)  # 30 ft
    h = 30.0
    assert s["L_w"] == pytest.approx(h * 0.3048)
    assert s["L_u"] == pytest.approx(h / (0.177 + 0.000823 * h) ** 1.2 * 0.3048)
    assert s["sigma_w"] == pytest.approx(0.77)
    assert s["sigma_u"] == pytest.approx(0.77 / (0.177 + 0.000823 * h) ** 0.4)
    # below 10 ft the 10 ft values are used
    assert W.dryden_scales(0.65, 7.7) == W.dryden_scales(10 * 0.3048, 7.7)


def test_shaping_filters_have_the_analytic_psd_and_variance():
    V = 5.0
    for comp, sigma, L in (("u", 1.3, 40.0), ("vw", 0.8, 6.0)):
        A, B, C = W._shaping_filter(sigma, L, V, comp)
        w = np.logspace(-3, 2, 200)
        H = np.array([(C @ np.linalg.solve(1j * wi * np.eye(A.shape[0]) - A, B))[0, 0] for wi in w])
        np.testing.assert_allclose(np.abs(H) ** 2, W.dryden_psd(w, sigma, L, V, "u" if comp == "u" else "v"),
                                   rtol=1e-10)
        # the exact discretization keeps the stationary variance sigma^2
        Phi, Qd = W._discretize(A, B, math.pi, 0.01)
        from scipy.linalg import solve_discrete_lyapunov

        P = solve_discrete_lyapunov(Phi, Qd)
        assert (C @ P @ C.T)[0, 0] == pytest.approx(sigma**2, rel=1e-6)


def test_dryden_time_series_spectra_match_the_analytic_psd():
    """Welch PSD of an 8000 s record, integrated over log-spaced bands, against the analytic PSD.

    h = 10 ft, V = 20 m/s: L_u / V = 1.15 s, so the record holds ~7000 correlation times (variance
    scatter ~2 %, tolerance 10 %). Welch with 8192-point segments averages ~390 half-overlapped
    segments; each band holds >= 4 bins: the lowest band scatters most (up to 11 % seen with 4000 s
    records over three seeds), tolerance 15 %.
    """
    V = 20.0
    wf = W.dryden(w20_m_s=7.7, height_m=3.048, duration_s=8000.0, seed=3, mean_speed_m_s=V, toward_deg=30.0)
    sc = wf.params
    d = np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    x = wf.values
    comps = {"u": x[:, :2] @ d - V, "v": x[:, :2] @ np.array([-d[1], d[0]]), "w": x[:, 2]}
    fs = 1 / wf.dt
    for c, series in comps.items():
        sigma, L = sc[f"sigma_{c}"], sc[f"L_{c}"]
        assert np.std(series) == pytest.approx(sigma, rel=0.10)
        f, pxx = signal.welch(series, fs=fs, nperseg=8192)
        analytic = 2 * math.pi * W.dryden_psd(2 * math.pi * f, sigma, L, V, "u" if c == "u" else "v")
        edges = np.logspace(math.log10(0.05), math.log10(5.0), 7)
        for lo, hi in zip(edges[:-1], edges[1:]):
            sel = (f >= lo) & (f < hi)
            assert sel.sum() >= 4
            got, want = np.trapezoid(pxx[sel], f[sel]), np.trapezoid(analytic[sel], f[sel])
            assert got == pytest.approx(want, rel=0.15), (c, lo, hi)


def test_dryden_is_seeded_and_hover_uses_the_convection_floor():
    a = W.dryden(duration_s=20.0, seed=5)
    b = W.dryden(duration_s=20.0, seed=5)
    np.testing.assert_array_equal(a.values, b.values)
    assert not np.array_equal(a.values, W.dryden(duration_s=20.0, seed=6).values)
    assert a.params["convection_speed_m_s"] == 1.0


def test_one_minus_cos_gust_shape():
    g = W.one_minus_cos(amplitude_m_s=3.0, t_start_s=2.0, length_s=4.0, toward_deg=90.0)
    v = g.at([1.9, 2.0, 3.0, 4.0, 6.0, 6.5])
    np.testing.assert_allclose(v[:, 1], [0.0, 0.0, 1.5, 3.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(v[:, [0, 2]], 0.0, atol=1e-12)


def test_fan_gust_ramp_hold_and_turbulence_intensity():
    f = W.fan_gust(peak_m_s=3.0, toward_deg=0.0, t_on_s=5.0, ramp_s=3.0, hold_s=60.0, turbulence=0.15, seed=2)
    t = np.arange(f.values.shape[0]) * f.dt
    north = f.values[:, 0]
    assert np.all(f.values[t < 5.0] == 0)
    hold = (t > 8.0) & (t < 68.0)
    assert np.mean(north[hold]) == pytest.approx(3.0, rel=0.03)
    # band-limited (2 Hz) turbulence over 60 s: ~750 correlation times -> std estimate within a few %
    assert np.std(north[hold]) / 3.0 == pytest.approx(0.15, rel=0.15)
    assert f.segments[0]["kind"] == "gust"


def test_gust_test_logs_the_anemometer():
    for kind in ("steps", "sweep"):
        g = W.gust_test(kind=kind, duration_s=60.0)
        assert g.anemometer and g.segments
        assert g.values[:, 1].max() > 2.5
    with pytest.raises(ParameterError, match="kind"):
        W.gust_test(kind="pulse")
