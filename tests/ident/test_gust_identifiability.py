"""Identifiability of E' from a gust test: unexcited wind columns held, CR / degenerate entries held, bounded.

Synthetic closed-loop lateral system of test_gust.py (known E', fixed seeds) and one short simulator flight.
"""

import numpy as np
import pytest

from heliid.ident.gust import (
    NOT_EXCITED,
    body_wind,
    fit_e_frequency,
    fit_e_time,
    identify_gust,
    relative_frobenius,
    wind_excitation,
)
from tests.ident.test_gust import INPUTS, OUTPUTS, STATES, A, B, C, E, model

FREE = [(1, 0), (1, 1), (2, 0), (2, 1)]
V_ENTRIES = [(1, 1), (2, 1)]
E_PHYS = E * 1.3  # a "physical" E' that is deliberately 30 % off, so holding it is visible
E_PHYS[1, 0] = -0.05


def side_fan_data(seed):
    """Truth simulation with u_wind = 0 (so the data agree with the wind it logs)."""
    from heliid.ident.time import simulate_linear
    from tests.ident.test_gust import K, fan_wind

    rng = np.random.default_rng(seed)
    dt, T = 0.01, 140.0
    t = np.arange(0, T, dt)
    exc = sum(0.004 * np.sin(2 * np.pi * f * t + rng.uniform(0, 6)) for f in np.geomspace(0.1, 3, 12))
    v_w = fan_wind(t, rng)
    wb = np.column_stack([np.zeros_like(t), v_w, np.zeros_like(t)])
    x = simulate_linear(A - B @ K, np.hstack([B, E]), np.eye(3), np.zeros((3, 4)), np.column_stack([exc, wb]), dt,
                        hold="linear")
    u = (-x @ K.T)[:, 0] + exc
    y = x[:, :2] + rng.normal(0, [0.0008, 0.004], (len(t), 2))
    import pandas as pd

    df = pd.DataFrame({"time": t, "phi": y[:, 0], "p": y[:, 1], "theta": 0.0, "psi": 0.0, "delta_lat": u,
                       "wind_n": rng.normal(0, 0.05, len(t)), "wind_e": v_w + rng.normal(0, 0.05, len(t)),
                       "wind_d": rng.normal(0, 0.05, len(t))})
    return body_wind(df[::2].reset_index(drop=True))


@pytest.fixture(scope="module")
def side():
    return [side_fan_data(s) for s in (1, 2)]


def test_excitation_sees_one_direction(side):
    ex = wind_excitation(side, INPUTS)
    assert ex["v_wind"]["excited"] and not ex["u_wind"]["excited"] and not ex["w_wind"]["excited"]
    assert ex["v_wind"]["rms_conditioned_m_s"] > 0.5
    # anemometer noise (0.05 m/s white at 50 Hz) low-passed to 2 Hz: ~0.05 sqrt(2 / 25) = 0.014 m/s
    assert ex["u_wind"]["rms_conditioned_m_s"] < 0.03


@pytest.mark.parametrize("method", ["time", "frequency"])
def test_side_fan_holds_u_column_and_fits_v(side, method):
    ex = wind_excitation(side, INPUTS)
    if method == "time":
        fit = fit_e_time(A, B, C, np.zeros((2, 1)), side, INPUTS, OUTPUTS, STATES, FREE, E_hold=E_PHYS,
                         excitation=ex)
    else:
        fit = fit_e_frequency(A, B, C, np.zeros((2, 1)), side, INPUTS, OUTPUTS, STATES, FREE, E_hold=E_PHYS,
                              excitation=ex)
    for i, j in FREE:
        name = f"E[{STATES[i]},{['u_wind', 'v_wind', 'w_wind'][j]}]"
        if j == 0:
            assert fit.held[name] == NOT_EXCITED and fit.E[i, j] == E_PHYS[i, j] and np.isnan(fit.cr[i, j])
        else:
            assert name not in fit.held
    est = np.array([fit.E[e] for e in V_ENTRIES])
    tru = np.array([E[e] for e in V_ENTRIES])
    # v column: time method within 3 CR (its bounds are exact LS bounds) and within 5 % overall;
    # frequency method within 15 % (its bounds miss the FRF bias: see test_gust.py)
    err = np.linalg.norm(est - tru) / np.linalg.norm(tru)
    if method == "time":
        # below the flapping break both entries act as E_p + (L_b / inv_tau) E_bs = E_p + 25 E_bs: that
        # combination is within 3 CR; the split along the collinear direction is biased beyond its bound
        # (measured ~7 CR, 3 % on E_p) with only one wind component excited, so only its accuracy is tested
        c = np.array([1.0, 25.0])
        k = [fit.free.index(e) for e in V_ENTRIES]
        sd = float(np.sqrt(c @ fit.cov[np.ix_(k, k)] @ c))
        assert abs(c @ (est - tru)) < 3 * sd, (c @ est, c @ tru, sd)
        assert err < 0.05, err
    else:
        assert err < 0.15, err


def test_identify_gust_notes_the_held_columns(side):
    raw = [side_fan_data(s).drop(columns=["u_wind", "v_wind", "w_wind"]) for s in (3, 4)]
    res = identify_gust(model(), raw, free=FREE, E_physical=E_PHYS)
    assert any("u_wind not excited" in n and "physical" in n for n in res.notes), res.notes
    assert any("w_wind not excited" in n for n in res.notes)
    for fit in res.fits.values():
        assert fit.held["E[p,u_wind]"] == NOT_EXCITED and fit.E[1, 0] == E_PHYS[1, 0]
    assert res.summary()[res.chosen]["held"]["E[b_s,u_wind]"] == NOT_EXCITED
    res0 = identify_gust(model(), raw, free=FREE, methods=("time",))  # no physical E': held at 0, said so
    assert res0.fits["time"].E[1, 0] == 0.0 and any("held at 0" in n for n in res0.notes)


# ------------------------------------------------------------------ degenerate (collinear) entries
# The same lateral dynamics with the flapping state split in two identical halves: p' = 150 (b1 + b2),
# b_k' = -p - 12 b_k + 60 delta + E_bk v. Only E_b1 + E_b2 (= 2 * 0.08) affects the outputs.
A4 = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, -0.5, 150.0, 150.0], [0.0, -1.0, -12.0, 0.0], [0.0, -1.0, 0.0, -12.0]])
B4 = np.array([[0.0], [0.0], [60.0], [60.0]])
C4 = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
STATES4 = ["phi", "p", "b1", "b2"]
FREE4 = [(1, 1), (2, 1), (3, 1)]


@pytest.mark.parametrize("E_hold", [None, "phys"])
def test_frequency_degenerate_entries_held_and_bounded(side, E_hold):
    Eh = None
    if E_hold == "phys":
        Eh = np.zeros((4, 3))
        Eh[1, 1], Eh[2, 1], Eh[3, 1] = -0.5, 0.1, 0.1
    fit = fit_e_frequency(A4, B4, C4, np.zeros((2, 1)), side, INPUTS, OUTPUTS, STATES4, FREE4, E_hold=Eh)
    assert np.all(np.isfinite(fit.E)) and np.max(np.abs(fit.E)) < 2.0, fit.E
    held = [k for k in ("E[b1,v_wind]", "E[b2,v_wind]") if k in fit.held]
    assert len(held) >= 1 and all("CR" in fit.held[k] or "implausible" in fit.held[k] for k in held), fit.held
    # the identifiable combination is still right (truth 0.16) when the held half is at a known value
    held_val = sum(0.0 if Eh is None else Eh[int(k[3]) + 1, 1] for k in held)
    free_val = sum(fit.E[i, 1] for i in (2, 3) if f"E[{STATES4[i]},v_wind]" not in fit.held)
    assert abs(held_val + free_val - 0.16) < 0.15 * 0.16, (held_val, free_val)
    for k in fit.free:
        if f"E[{STATES4[k[0]]},v_wind]" not in fit.held:
            assert np.isfinite(fit.cr[k]) and fit.cr[k] < 0.5 * abs(fit.E[k])


def test_time_degenerate_entries_held_and_bounded(side):
    fit = fit_e_time(A4, B4, C4, np.zeros((2, 1)), side, INPUTS, OUTPUTS, STATES4, FREE4)
    assert np.all(np.isfinite(fit.E)) and np.max(np.abs(fit.E)) < 2.0, fit.E
    assert any(k in fit.held for k in ("E[b1,v_wind]", "E[b2,v_wind]")), (fit.held, fit.E, fit.cr)
    assert abs(fit.E[2, 1] + fit.E[3, 1] - 0.16) < 0.05 * 0.16


# ------------------------------------------------------------------ simulator flight
@pytest.mark.parametrize("second_order", [
    False,
    # known defect: on this 90 s flight (one fan switched 0 <-> 1.5 m/s, no turbulence) v_wind^2 is nearly a
    # rescaled v_wind (variance inflation 7.8, below VIF_MAX 10): E[r,v_wind^2] -0.128 +- 0.012 (physical
    # -0.06) and E[r,v_wind] -1.11 against -1.30, v column 14.5 % off (linear terms: 6.6 %)
    pytest.param(True, marks=pytest.mark.xfail(strict=True, reason="second-order terms on a two-level fan flight")),
])
def test_simulator_side_fan_holds_u_w_and_fits_v_column(second_order):
    from heliid.model import HelicopterParams, trim
    from heliid.model.linearize import linearize
    from heliid.sim import manoeuvres, simulate, wind

    P = HelicopterParams.paper()
    g = wind.gust_test("steps", duration_s=90.0, seed=3, toward_deg=90.0, peak_m_s=1.5)
    r = simulate(P, manoeuvres.hover(90.0), wind=g, seed=3)
    assert r.failure is None
    lin = linearize(P, trim(P, height=5.0)).reduce("paper9")
    E_phys = lin.E * 1.2  # the physical prior, deliberately 20 % off
    res = identify_gust(lin.to_model(), [r.to_flight()], E_physical=E_phys, methods=("time",),
                        second_order=second_order)
    fit = res.fits["time"]
    st = lin.states
    for i, j in fit.free:
        if j != 1:  # the fan blows east at heading ~0: u_wind and w_wind only carry 5 % cross-turbulence
            assert fit.held[f"E[{st[i]},{['u_wind', 'v_wind', 'w_wind'][j]}]"] == NOT_EXCITED
            assert fit.E[i, j] == E_phys[i, j]
    # the v column, estimated, against linearize()'s at zero wind (measured 6.6 %; r/v 5.8 % off)
    v = [i for i, j in fit.free if j == 1]
    err = np.linalg.norm(fit.E[v, 1] - lin.E[v, 1]) / np.linalg.norm(lin.E[v, 1])
    assert err < 0.10, (fit.E[v, 1], lin.E[v, 1])
    r_i = st.index("r")
    assert abs(fit.E[r_i, 1] / lin.E[r_i, 1] - 1) < 0.10
    assert relative_frobenius(fit.E, lin.E) < relative_frobenius(E_phys, lin.E)


@pytest.mark.parametrize("conditioning, coherence_min, min_points", [
    ("miso", 0.9955, 5),       # 3 points reach it
    ("known_b", 0.9999, 20),   # 16 points reach it (q = p less the controls' share: coherence near 1)
])
def test_frequency_entry_of_a_measured_state_needs_its_own_output(side, conditioning, coherence_min, min_points):
    """With coherence demanded that fewer than min_points p/v_wind points reach, E[p,v_wind] is not fitted from
    cross-couplings: it is held (at the physical value), and said so."""
    ex = wind_excitation(side, INPUTS)
    fit = fit_e_frequency(A, B, C, np.zeros((2, 1)), side, INPUTS, OUTPUTS, STATES, V_ENTRIES, E_hold=E_PHYS,
                          excitation=ex, coherence_min=coherence_min, min_points=min_points,
                          conditioning=conditioning)
    assert fit.held["E[p,v_wind]"].startswith("held: not identified (p has")
    assert fit.E[1, 1] == E_PHYS[1, 1]
