"""Cramer-Rao bounds, insensitivities and structure reduction against known answers.

Oracles: a Monte Carlo spread of estimates on synthetic FRFs whose noise matches the statistics' stated
assumption (20 independent points per pair, equal weighted variance of magnitude and phase residuals),
closed forms of the insensitivity for a gain and a delay (uncorrelated by construction), and a structure
with a redundant (perfectly correlated) and a dead parameter.
"""

import numpy as np
import pytest

from heliid.ident.fit import DB, DEG, W_G, W_P, coherence_weight, fit_statespace, select_pairs
from heliid.ident.frf import FRF
from heliid.ident.stats import N_W, fit_statistics, reduce_structure
from heliid.ident.structures import Param, Structure

COH = 0.9


def second_order(k=25.0, c=4.0, g=30.0, free=("k", "c", "g")):
    """y/u = g / (s^2 + c s + k): states x1, x2 (x1' = x2, x2' = -k x1 - c x2 + g u), output x1."""
    params = [Param("k", k, (("F", "x2", "x1", -1.0),), free="k" in free),
              Param("c", c, (("F", "x2", "x2", -1.0),), free="c" in free),
              Param("g", g, (("G", "x2", "u", 1.0),), free="g" in free)]
    F = np.array([[0.0, 1.0], [0.0, 0.0]])
    return Structure("so", ["x1", "x2"], ["u"], ["x1"], params, {"F": F, "H0": np.array([[1.0, 0.0]])})


def noisy_frf(T, w, rng, sigma_db):
    """Log-normal noise with equal *weighted* variance in magnitude (dB) and phase (deg) residuals."""
    sig_mag = sigma_db / DB  # natural log of magnitude
    sig_ph = sigma_db * np.sqrt(W_G / W_P) / DEG  # rad, so that sqrt(W_P) * deg error ~ sqrt(W_G) * dB error
    L = sig_mag * rng.standard_normal(T.shape) + 1j * sig_ph * rng.standard_normal(T.shape)
    return FRF(w, T * np.exp(L), np.full(T.shape, COH), np.full(T.shape, 0.05), ["u"], ["x1"])


def test_cramer_rao_matches_monte_carlo_spread():
    truth = second_order()
    w = np.geomspace(1.0, 20.0, N_W)  # the statistics' assumption: N_W independent points per pair
    T = truth.frequency_response(w)
    rng = np.random.default_rng(11)
    est, crs, inside = [], [], 0
    n_runs = 300
    for _ in range(n_runs):
        frf = noisy_frf(T, w, rng, sigma_db=0.8)
        fit = fit_statespace(frf, truth, select_pairs(frf, ["x1/u"]))
        st = fit_statistics(fit)
        est.append(st.values)
        crs.append(st.cr)
        inside += np.all(np.abs(st.values - truth.free_vector()) <= 2 * st.cr)
    est, crs = np.array(est), np.array(crs)
    spread = est.std(axis=0, ddof=1)
    mean_cr = crs.mean(axis=0)
    # the bound predicts the spread (Monte Carlo error of a std from 300 runs is ~4 %)
    np.testing.assert_allclose(mean_cr, spread, rtol=0.15)
    # unbiased to well inside the spread
    assert np.all(np.abs(est.mean(axis=0) - truth.free_vector()) < 0.25 * spread)
    # joint 2-sigma coverage of three parameters: 0.954^3 ~ 0.87 if the bounds are right
    assert 0.78 <= inside / n_runs <= 0.95


def gain_delay(g=5.0, tau=0.04, a=3.0):
    """y/u = g exp(-tau s) / (s + a), a fixed: g only moves magnitude, tau only phase."""
    params = [Param("a", a, (("F", "x", "x", -1.0),), free=False),
              Param("g", g, (("G", "x", "u", 1.0),)),
              Param("tau_u", tau, (), 0.0, 0.5, delay_of="u", removable=False)]
    return Structure("gd", ["x"], ["u"], ["x1"], params, {"H0": np.array([[1.0]])})


def test_insensitivity_closed_form_and_equal_to_cr_when_uncorrelated():
    s = gain_delay()
    w = np.geomspace(0.5, 30.0, 37)
    frf = noisy_frf(s.frequency_response(w), w, np.random.default_rng(5), sigma_db=0.5)
    fit = fit_statespace(frf, s, select_pairs(frf, ["x1/u"]))
    st = fit_statistics(fit)
    n_w = len(w)
    wc = float(coherence_weight(COH))
    s2 = fit.J_ave / (2 * N_W - 2)  # one pair, two free parameters
    g, tau = st.values
    # d/dg of the magnitude residual: -DB/g at every point; phase residual does not depend on g
    F_gg = (20.0 / n_w) * wc * W_G * n_w * (DB / g) ** 2 / s2
    # d/dtau of the phase residual: DEG * w_k (log T_model has -j w tau)
    F_tt = (20.0 / n_w) * wc * W_P * DEG**2 * np.sum(w**2) / s2
    np.testing.assert_allclose(st.insensitivity, [1 / np.sqrt(F_gg), 1 / np.sqrt(F_tt)], rtol=1e-4)
    # magnitude and phase information are orthogonal here: CR = I and no correlation
    np.testing.assert_allclose(st.cr, st.insensitivity, rtol=1e-4)
    assert abs(st.correlation[0, 1]) < 1e-4
    np.testing.assert_allclose(st.insensitivity_percent, 100 * st.insensitivity / np.abs(st.values))


def test_cr_exceeds_insensitivity_when_correlated():
    truth = second_order()
    w = np.geomspace(1.0, 20.0, 40)
    frf = noisy_frf(truth.frequency_response(w), w, np.random.default_rng(2), sigma_db=0.5)
    st = fit_statistics(fit_statespace(frf, truth, select_pairs(frf, ["x1/u"])))
    assert np.all(st.cr >= st.insensitivity * (1 - 1e-9))
    assert np.max(np.abs(st.correlation[np.triu_indices(3, 1)])) > 0.3


def test_reduction_drops_redundant_and_dead_parameters():
    # g1 and g2 sit on the same entry (only g1 + g2 is identifiable); "dead" moves a state nothing observes
    g_total = 30.0
    params = [Param("k", 25.0, (("F", "x2", "x1", -1.0),)),
              Param("c", 4.0, (("F", "x2", "x2", -1.0),)),
              Param("g1", 0.7 * g_total, (("G", "x2", "u", 1.0),), removable=False),
              Param("g2", 0.3 * g_total, (("G", "x2", "u", 1.0),)),
              Param("dead", -2.0, (("F", "x3", "x3", 1.0),))]
    F = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    s = Structure("red", ["x1", "x2", "x3"], ["u"], ["x1"], params,
                  {"F": F, "H0": np.array([[1.0, 0.0, 0.0]])})
    w = np.geomspace(1.0, 20.0, 40)
    frf = noisy_frf(s.frequency_response(w), w, np.random.default_rng(3), sigma_db=0.3)
    start = s.with_values({"k": 20.0, "c": 5.0, "g1": 15.0, "g2": 5.0})
    fit = fit_statespace(frf, start, select_pairs(frf, ["x1/u"]))
    st0 = fit_statistics(fit)
    assert np.isinf(st0.insensitivity_percent[st0.names.index("dead")])
    assert st0.cr_percent[st0.names.index("g2")] > 100  # the redundant pair is unidentifiable
    fit2, st, log = reduce_structure(fit)
    dropped = [e["dropped"] for e in log if e["dropped"]]
    assert dropped[0] == "dead"  # infinite insensitivity goes first
    assert len(dropped) == 2 and dropped[1] in ("g1", "g2")
    assert set(st.names) == {"k", "c", "g1", "g2"} - {dropped[1]}
    assert np.all(st.cr_percent < 20) and np.all(st.insensitivity_percent < 10)
    v = fit2.values
    assert v["g1"] + v["g2"] == pytest.approx(g_total, rel=0.02)  # the identifiable combination survives
    assert v["k"] == pytest.approx(25.0, rel=0.02)
    assert [e["step"] for e in log] == list(range(len(log)))
    assert all(np.isfinite(e["J_ave"]) for e in log)
