"""Manoeuvre signals against their defining formulas, re-derived independently here."""

import math

import numpy as np
import pytest

from heliid.errors import ParameterError
from heliid.sim import manoeuvres as M


def _zero_crossing_freqs(t, x):
    """Instantaneous frequency from successive zero crossings (half periods), at the mid-times."""
    s = np.sign(x)
    idx = np.flatnonzero(s[:-1] * s[1:] < 0)
    tc = t[idx] - x[idx] * (t[idx + 1] - t[idx]) / (x[idx + 1] - x[idx])
    return 0.5 * (tc[1:] + tc[:-1]), 0.5 / np.diff(tc)


def test_tischler_sweep_follows_the_exponential_frequency_law():
    f0, f1, T = 0.2, 5.0, 60.0
    t = np.arange(0, 2 / f0 + T, 1e-4)
    x, f_inst = M.tischler_signal(t, 1.0, f0, f1, T)
    tm, fz = _zero_crossing_freqs(t, x)
    tau = tm - 2 / f0
    expected = np.where(tau < 0, f0, f0 + 0.0187 * (np.exp(4 * tau / T) - 1) * (f1 - f0))
    sel = (tau > 1.0) | (tau < -1.0)
    np.testing.assert_allclose(fz[sel], expected[sel], rtol=0.02)
    # two full cycles at f_min before the sweep, and K(T) ~ 1 (w reaches w_max)
    assert np.sum((tm < 2 / f0)) in (3, 4)
    assert f_inst[-1] == pytest.approx(f1, rel=0.01)


def test_tischler_manoeuvre_segments_and_back_to_trim():
    m = M.tischler_sweep(axis="lon", amplitude=0.01, f_min_hz=0.5, f_max_hz=8.0, duration_s=40.0)
    sweeps = [s for s in m.segments if s["kind"] == "sweep"]
    assert len(sweeps) == 1 and sweeps[0]["axis"] == "lon"
    s = sweeps[0]
    e = m.excitation_at(np.arange(0, m.duration_s, 0.005))
    t = np.arange(0, m.duration_s, 0.005)
    assert np.max(np.abs(e[:, 1])) == pytest.approx(0.01, rel=1e-3)
    assert np.all(e[(t < s["t_start"]) | (t > s["t_end"] + 0.01), 1] == 0)
    assert np.all(e[:, [0, 2, 3]] == 0)


def _ardupilot_update(time, mag, f_start, f_stop, record, fade_in, fade_out, const_freq):
    """Scalar transcription of ArduPilot's Chirp::update (AP_Math/chirp.cpp)."""
    wmin, wmax = 2 * math.pi * f_start, 2 * math.pi * f_stop
    B = math.log(wmax / wmin)
    if time <= 0:
        window = 0.0
    elif time <= fade_in:
        window = 0.5 - 0.5 * math.cos(math.pi * time / fade_in)
    elif time <= record - fade_out:
        window = 1.0
    elif time <= record:
        window = 0.5 - 0.5 * math.cos(math.pi * (time - (record - fade_out)) / fade_out + math.pi)
    else:
        window = 0.0
    if time <= 0:
        return 0.0
    if time <= const_freq:
        return window * mag * math.sin(wmin * time - wmin * const_freq)
    if time <= record:
        e = math.exp(B * (time - const_freq) / (record - const_freq))
        return window * mag * math.sin((wmin * (record - const_freq) / B) * (e - 1))
    return 0.0


def test_ardupilot_chirp_equals_the_firmware_formula():
    args = (0.7, 0.5, 12.0, 30.0, 6.0, 2.0, 4.0)
    t = np.linspace(-1, 32, 5001)
    x, _ = M.ardupilot_chirp_signal(t, *args)
    ref = np.array([_ardupilot_update(tt, *args) for tt in t])
    np.testing.assert_allclose(x, ref, atol=1e-12)
    m = M.ardupilot_chirp(axis="ped", f_min_hz=0.5, duration_s=30.0)
    sweep = [s for s in m.segments if s["kind"] == "sweep"][0]
    assert sweep["t_start"] == pytest.approx(1.0) and sweep["t_end"] == pytest.approx(31.0)


def test_multisines_are_orthogonal_with_low_peak_factor():
    T, rate = 20.0, 200.0
    sig, harmonics, pfs = M.multisine_signals(3, T, 0.1, 4.0, rate)
    n = sig.shape[0]
    for i in range(3):
        for j in range(i + 1, 3):
            c = np.dot(sig[:, i], sig[:, j]) / math.sqrt(np.dot(sig[:, i], sig[:, i]) * np.dot(sig[:, j], sig[:, j]))
            assert abs(c) < 1e-10
        # energy only at this axis's own harmonics, interleaved with the others
        X = np.abs(np.fft.rfft(sig[:, i])) / n
        own = set(harmonics[i].tolist())
        others = [k for k in range(X.size) if k not in own]
        assert X[others].max() < 1e-10 * X[harmonics[i]].max()
        pf = (sig[:, i].max() - sig[:, i].min()) / (2 * math.sqrt(2) * math.sqrt(np.mean(sig[:, i] ** 2)))
        assert pf == pytest.approx(pfs[i], rel=1e-12)
        assert pf < 1.5  # Schroeder phases + clipping: typically 1.1-1.3; a random-phase sum is ~2
        assert np.max(np.abs(sig[:, i])) == pytest.approx(1.0)
    assert sorted(np.concatenate(harmonics).tolist()) == list(range(2, 81))


def test_multisine_manoeuvre_reports_peak_factor_and_segments():
    m = M.multisine(axis="all", amplitude=0.01, duration_s=45.0, period_s=20.0)
    sweeps = [s for s in m.segments if s["kind"] == "sweep"]
    assert [s["axis"] for s in sweeps] == list(M.AXES)
    assert all(s["t_end"] - s["t_start"] == pytest.approx(40.0) for s in sweeps)
    assert set(m.info["peak_factor"]) == set(M.AXES)


def test_doublet_and_3211_shapes():
    m = M.doublet(axis="lat", amplitude=0.02, pulse_s=0.5, lead_s=2.0)
    t = np.arange(0, m.duration_s, 0.005)
    e = m.excitation_at(t)[:, 0]
    assert np.all(e[(t >= 2.0) & (t < 2.5 - 1e-9)] == 0.02)
    assert np.all(e[(t >= 2.5 + 0.005) & (t < 3.0 - 0.005)] == -0.02)
    assert np.all(e[(t > 3.005) | (t < 2.0 - 0.005)] == 0)
    m = M.three_two_one_one(axis="col", amplitude=0.004, pulse_s=0.3, lead_s=1.0)
    t = np.arange(0, m.duration_s, 0.001)
    e = m.excitation_at(t)[:, 3]
    active = np.flatnonzero(e != 0)
    seg = np.sign(e[active[0]: active[-1] + 1])
    change = np.flatnonzero(np.diff(seg) != 0)
    bounds = np.r_[0, change + 1, seg.size]
    widths = np.diff(bounds) * 0.001
    signs = seg[bounds[:-1]]
    # +3, -2, +1, -1 pulses (the linear ramps between grid points shift each edge by < one 5 ms grid step)
    np.testing.assert_allclose(widths, [0.9, 0.6, 0.3, 0.3], atol=0.006)
    np.testing.assert_array_equal(signs, [1, -1, 1, -1])
    assert np.max(np.abs(e)) == pytest.approx(0.004)


def test_paper_profile_reference_is_smooth_and_consistent():
    m = M.paper_profile(duration_s=60.0)
    ref, dt = m.reference, m.reference_dt
    h = -ref[:, 2]
    assert h[0] == pytest.approx(0.20) and h.max() == pytest.approx(0.65)
    assert h[-1] == pytest.approx(0.17)
    assert math.degrees(ref[-1, 9]) == pytest.approx(273.5 - 360.0)
    np.testing.assert_allclose(np.gradient(ref[:, 2], dt), ref[:, 5], atol=2e-3)
    np.testing.assert_allclose(np.gradient(ref[:, 5], dt), ref[:, 8], atol=2e-3)
    phases = [s["name"] for s in m.segments if s["kind"] == "phase"]
    assert phases == ["ground", "takeoff", "hover", "turn", "hover", "landing", "ground"]
    assert m.start == "ground"


def test_bad_options_are_one_line_errors():
    with pytest.raises(ParameterError, match="f_max_hz"):
        M.tischler_sweep(f_min_hz=2.0, f_max_hz=1.0)
    with pytest.raises(ParameterError, match="unknown axis"):
        M.doublet(axis="roll")
    with pytest.raises(ParameterError, match="does not take"):
        M.build_manoeuvre("hover", f_min_hz=1.0)
    with pytest.raises(ParameterError, match="unknown manoeuvre"):
        M.build_manoeuvre("loop")
