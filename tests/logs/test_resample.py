"""The uniform table: anti-aliasing, accuracy on jittered and slow streams, gaps, holds (oracles: closed forms)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import signal

from heliid.errors import HeliidError
from heliid.logs import make_uniform
from heliid.logs.resample import antialias_taps, default_rate_hz


def _sine_fit(t, y, f):
    """Amplitude and phase of the f-Hz sine in y (least squares)."""
    a = np.c_[np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)]
    c = np.linalg.lstsq(a, y, rcond=None)[0]
    return float(np.hypot(*c)), float(np.arctan2(c[1], c[0]))


def _interior(u, col, trim=60):
    ok = np.isfinite(u[col].to_numpy())
    return u["time"].to_numpy()[ok][trim:-trim], u[col].to_numpy()[ok][trim:-trim]


@pytest.mark.parametrize("f_hz", [2.0, 10.0, 38.0])
def test_passband_kept_with_zero_phase(f_hz):
    t = np.arange(0, 20, 1e-3)
    u = make_uniform({"imu": pd.DataFrame({"time": t, "p": np.sin(2 * np.pi * f_hz * t)})}, rate_hz=100.0)
    amp, phase = _sine_fit(*_interior(u, "p"), f_hz)
    assert abs(amp - 1) < 1e-3 and abs(phase) < 1e-6  # no delay: identification is sensitive to phase


@pytest.mark.parametrize("f_hz", [55.0, 70.0, 130.0, 240.0])
def test_above_grid_nyquist_is_attenuated_not_aliased(f_hz):
    t = np.arange(0, 20, 1e-3)
    x = np.sin(2 * np.pi * f_hz * t)
    u = make_uniform({"imu": pd.DataFrame({"time": t, "p": x})}, rate_hz=100.0)
    alias = abs(f_hz - 100.0 * round(f_hz / 100.0))
    amp, _ = _sine_fit(*_interior(u, "p"), alias)
    assert amp < 10 ** (-55 / 20)
    naive = x[::10]  # plain decimation folds it back at full amplitude: the test can tell the difference
    assert _sine_fit(t[::10], naive, alias)[0] > 0.9


def test_filter_meets_its_specification():
    taps = antialias_taps(1000.0, 100.0)
    w, h = signal.freqz(taps, worN=20000, fs=1000.0)
    assert np.max(np.abs(20 * np.log10(np.abs(h[w <= 40.0])))) < 0.02
    assert np.max(20 * np.log10(np.abs(h[w >= 50.0]) + 1e-300)) <= -60.0
    assert antialias_taps(100.0, 100.0) is None and antialias_taps(50.0, 100.0) is None


def test_jittered_timestamps():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, 20000))
    u = make_uniform({"imu": pd.DataFrame({"time": t, "q": np.sin(2 * np.pi * 5 * t)})}, rate_hz=100.0)
    tt, y = _interior(u, "q", 5)
    assert np.max(np.abs(y - np.sin(2 * np.pi * 5 * tt))) < 1e-3


def test_slow_stream_upsampled_smoothly():
    t = np.arange(0, 20, 0.1)
    u = make_uniform({"gps": pd.DataFrame({"time": t, "pos_n": np.sin(2 * np.pi * 0.5 * t)})}, rate_hz=100.0)
    tt, y = _interior(u, "pos_n", 1)
    assert np.max(np.abs(y - np.sin(2 * np.pi * 0.5 * tt))) < 1e-3
    assert u["time"].iloc[0] == 0.0 and np.allclose(np.diff(u["time"]), 0.01)


def test_on_grid_stream_copied_bit_for_bit_and_gaps_are_nan():
    rng = np.random.default_rng(0)
    t = np.arange(1000) / 100.0
    x = rng.standard_normal(1000)
    keep = (t < 3.0) | (t > 4.0)
    u = make_uniform({"imu": pd.DataFrame({"time": t[keep], "r": x[keep]})}, rate_hz=100.0)
    got = u.set_index("time")["r"]
    assert np.array_equal(got[t[keep]].to_numpy(), x[keep])
    inside = (u["time"] > 3.0) & (u["time"] < 4.0)
    assert inside.sum() > 90 and u["r"][inside].isna().all()


def test_nan_in_source_stays_local():
    t = np.arange(0, 10, 0.01)
    x = np.sin(t)
    x[500] = np.nan
    u = make_uniform({"imu": pd.DataFrame({"time": t, "p": x})}, rate_hz=100.0)
    assert np.isnan(u["p"].to_numpy()).sum() == 1 and np.isnan(u["p"].to_numpy()[500])


def test_discrete_channel_is_held_not_filtered():
    t = np.array([0.0, 1.0, 2.5, 4.0])
    mode = np.array([1, 2, 3, 3], dtype=np.int16)
    imu_t = np.arange(0, 4.001, 0.01)
    u = make_uniform(
        {
            "status": pd.DataFrame({"time": t, "flight_mode": mode}),
            "imu": pd.DataFrame({"time": imu_t, "p": np.zeros_like(imu_t)}),
        },
        rate_hz=100.0,
    )
    fm = u.set_index("time")["flight_mode"]
    assert fm[0.99] == 1 and fm[1.0] == 2 and fm[2.49] == 2 and fm[2.5] == 3


def test_channels_from_several_tables_on_one_grid():
    ti, tg = np.arange(0, 5, 0.002), np.arange(0, 5, 0.1)
    u = make_uniform(
        {
            "imu": pd.DataFrame({"time": ti, "p": np.sin(ti)}),
            "gps": pd.DataFrame({"time": tg, "pos_n": tg.copy()}),
            "truth": pd.DataFrame({"time": ti, "p": np.zeros_like(ti)}),
        }
    )
    assert default_rate_hz({"imu": pd.DataFrame({"time": ti, "p": ti})}) == 500.0
    assert list(u.columns) == ["time", "p", "pos_n"]
    ok = np.isfinite(u["pos_n"])
    assert np.allclose(u["pos_n"][ok], u["time"][ok], atol=1e-9)  # cubic through a line is the line
    assert np.allclose(u["p"], np.sin(u["time"]), atol=1e-9)  # truth table ignored


def test_damaged_timestamps_do_not_explode_the_grid():
    t = np.arange(0, 10, 0.01)
    t[300] = 1e12
    u = make_uniform({"imu": pd.DataFrame({"time": t, "p": np.sin(t)})}, rate_hz=100.0)
    assert len(u) < 1100
    with pytest.raises(HeliidError, match="no canonical"):
        make_uniform({"x": pd.DataFrame({"time": t, "foo": t})})
