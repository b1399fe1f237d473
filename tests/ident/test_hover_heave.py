"""The ``hover`` structure's collective axis against an oracle with known truth: the EXACT frequency response of
the full 23-state linearization (python-control), times the simulator's 2.5 ms command hold, fitted from the
benchmark's perturbed prior (k_beta +40 %, Lock number +25 %, k_lat -15 %, k_lon +10 %).

The prior's linearization fills every entry the structure does not identify. The collective's couplings into
the fitted roll and lateral-force pairs, L_col = dT/d(delta_col) l_hg sin(b_s0) / Jx and Y_col = dT/d(delta_col)
sin(b_s0) / m (eq. 9 at the trim flapping b_s0), come out 23 % low from that prior; held fixed there, the fit put
the misfit into the collective delay (5.1 ms, the hold is 2.5), N_col (+1.7 %) and the rotor terms (inv_tau
+1.5 %, M_a +0.7 %), the biases the simulator flights showed. Identified, they leave the hold and the terms
within a few tenths of a percent.

Speed flapping (ERRATA row 13) enters eq. 13 divided by tau_mr, as every flapping input does. Its entries taken
whole from the prior carried the prior's tau_mr (25 % off) and biased B_lat, A_lon, B_a and X_a by -0.4 to -0.6 %;
``hover`` puts the known (da/dmu)/(Omega R) on inv_tau's entries instead.
"""

from __future__ import annotations

import numpy as np
import pytest

from heliid.ident.freq import identify_freq
from heliid.ident.frf import FRF, frequency_grid
from heliid.ident.structures import get_structure, measured_outputs

INPUTS = ["delta_lat", "delta_lon", "delta_ped", "delta_col"]
OUTPUTS = ["p", "q", "r", "ax", "ay", "az"]
#: the pairs and fit ranges (rad/s) the pipeline chose on the benchmark's simulator flights (seeds 1, 2)
RANGES = {"p/delta_lat": (1.04, 28.27), "p/delta_lon": (3.76, 19.59), "p/delta_col": (7.15, 28.27),
          "q/delta_lon": (1.04, 28.27), "r/delta_ped": (1.04, 28.27), "r/delta_col": (2.61, 28.27),
          "ax/delta_lon": (2.61, 24.64), "ay/delta_lat": (8.59, 25.80), "ay/delta_col": (4.32, 28.27),
          "az/delta_col": (1.89, 28.27)}
#: the free set the structure reduction kept on those flights; the speed derivatives it dropped are held at the
#: truth here, so that what is measured is the effect of the collective couplings alone
FREE = ["X_u", "X_a", "Y_b", "Z_w", "Z_col", "L_b", "M_a", "inv_tau", "B_a", "B_lat", "A_lon", "N_col", "N_r",
        "N_servo", "tau_col"]
HOLD_S = 2.5e-3  # half the 200 Hz controller period (tests/model/test_simulator_vs_linearization.py)


@pytest.fixture(scope="module")
def oracle():
    import control

    from heliid.model import HelicopterParams, linearize, trim

    p = HelicopterParams.paper()
    lin = linearize(p, trim(p, height=5.0))
    prior = p.replace(k_beta=p.k_beta * 1.4, lock_number=p.lock_number * 1.25, k_lat=p.k_lat * 0.85,
                      k_lon=p.k_lon * 1.1)
    prior_lin = linearize(prior, trim(prior, height=5.0))
    w = frequency_grid(0.2, 28.27, 120)
    C, D = measured_outputs(lin, OUTPUTS)  # rates, and the specific force at the CG
    full = control.ss(np.asarray(lin.A), np.asarray(lin.B), C, D)
    T = np.transpose(control.frequency_response(full, w).complex, (2, 0, 1)) * np.exp(-1j * w * HOLD_S)[:, None, None]
    exact = FRF(w, T, np.full(T.shape, 0.99), np.full(T.shape, 0.01), INPUTS, OUTPUTS)
    truth_s = get_structure("hover", linear=lin, params=p)
    truth = {q.name: q.value for q in truth_s.params}
    return exact, truth, prior, prior_lin


def _untied_speed_flapping(s, prior_lin):
    """The former structure: A_u, B_v hold the prior linearization's whole entries, inv_tau only its diagonal."""
    from dataclasses import replace

    sn, A = list(prior_lin.states), np.asarray(prior_lin.A)
    whole = {"A_u": A[sn.index("a_s"), sn.index("u")], "B_v": A[sn.index("b_s"), sn.index("v")]}
    out = []
    for q in s.params:
        if q.name == "inv_tau":
            q = replace(q, entries=tuple(e for e in q.entries if e[1] == e[2]))
        elif q.name in whole:
            q = replace(q, value=float(whole[q.name]))
        out.append(q)
    return replace(s, params=out)


def _fit(oracle, extra_free, untie=False):
    exact, truth, prior, prior_lin = oracle
    s = get_structure("hover", params=prior, linear=prior_lin)
    if untie:
        s = _untied_speed_flapping(s, prior_lin)
    held = {q.name: (HOLD_S if q.delay_of else truth[q.name]) for q in s.params
            if q.name not in FREE + ["L_col", "Y_col"] + (["A_u", "B_v"] if untie else []) and q.name in truth}
    s = s.with_values(held).with_free(FREE + list(extra_free))
    res = identify_freq([], s, frf=exact, sweep_floor_factor=None, reduce=False, pairs=list(RANGES),
                        ranges=RANGES)
    return res.fit.values, truth


def test_hover_identifies_the_collective_couplings():
    s = get_structure("hover")
    for name, (row, col) in {"L_col": ("p", "delta_col"), "Y_col": ("v", "delta_col")}.items():
        q = s.param(name)
        assert q.free and q.removable and q.entries == (("G", row, col, 1.0),)
        assert q.prior == q.value  # the reduction drops it to its physical prior, not to 0


def test_hover_collective_axis_fitted_to_the_exact_response(oracle):
    vals, truth = _fit(oracle, ["L_col", "Y_col"])
    assert abs(vals["tau_col"] - HOLD_S) < 0.25e-3, vals["tau_col"]  # measured 2.44 ms
    for name, tol in (("N_col", 0.6), ("Z_col", 0.3), ("inv_tau", 0.5), ("M_a", 0.5), ("B_a", 0.5), ("X_a", 0.5),
                      ("Y_b", 0.5), ("L_col", 0.5), ("Y_col", 2.0)):
        err = 100 * (vals[name] - truth[name]) / abs(truth[name])
        assert abs(err) < tol, (name, err)  # measured -0.29, -0.03, +0.22, +0.13, -0.23, -0.15, +0.01, -0.03, +1.07


def test_collective_couplings_held_at_the_prior_bias_the_fit(oracle):
    """The same fit with L_col, Y_col held at the prior's values (23 % low): the former structure. It must show
    the bias, or the test above proves nothing."""
    _, _, prior, prior_lin = oracle
    s = get_structure("hover", params=prior, linear=prior_lin)
    _, truth, _, _ = oracle
    assert s.param("L_col").value < 0.85 * truth["L_col"] and s.param("Y_col").value < 0.85 * truth["Y_col"]
    vals, truth = _fit(oracle, [])
    assert vals["tau_col"] > 4e-3, vals["tau_col"]  # measured 5.07 ms
    assert 100 * (vals["N_col"] - truth["N_col"]) / abs(truth["N_col"]) > 1.0  # measured +1.73 %
    assert 100 * (vals["inv_tau"] - truth["inv_tau"]) / abs(truth["inv_tau"]) > 1.0  # measured +1.52 %


def test_speed_flapping_is_tied_to_inv_tau():
    """At the full linearization the tie reproduces its speed-flapping entries exactly, and they follow inv_tau."""
    from heliid.model import HelicopterParams, linearize, trim

    p = HelicopterParams.paper()
    lin = linearize(p, trim(p, height=5.0))
    sn, A_full = list(lin.states), np.asarray(lin.A)
    s = get_structure("hover", params=p, linear=lin)
    assert s.param("A_u").value == 0.0 and s.param("B_v").value == 0.0
    A = s.state_space()[0]
    for r, c in (("a_s", "u"), ("b_s", "v")):
        full = A_full[sn.index(r), sn.index(c)]
        assert abs(full) > 1e-3
        assert A[s.states.index(r), s.states.index(c)] == pytest.approx(full, rel=1e-12)
    A2 = s.state_space({"inv_tau": 2 * s.param("inv_tau").value})[0]
    assert A2[s.states.index("a_s"), s.states.index("u")] == pytest.approx(2 * A_full[sn.index("a_s"), sn.index("u")])
    # without a linear model: (da/dmu)/(Omega R), from the parameters
    s0 = get_structure("hover", params=p)
    k = [e[3] for e in s0.param("inv_tau").entries if e[1:3] == ("a_s", "u")]
    assert k == [pytest.approx(p.da_dmu / (p.omega_mr * p.R_mr))]


def test_speed_flapping_held_at_the_prior_biases_the_fit(oracle):
    """The same exact-response fit with A_u, B_v at the prior's whole entries (the prior's tau_mr in them): the
    lateral and longitudinal control terms come out low; tied (test above) they are within 0.1 %."""
    vals, truth = _fit(oracle, ["L_col", "Y_col"], untie=True)
    for name in ("B_lat", "A_lon"):
        err = 100 * (vals[name] - truth[name]) / abs(truth[name])
        assert err < -0.3, (name, err)  # measured -0.40, -0.49 % (tied: +0.06, +0.01 %)
    tied, _ = _fit(oracle, ["L_col", "Y_col"])
    for name in ("B_lat", "A_lon"):
        assert abs(100 * (tied[name] - truth[name]) / abs(truth[name])) < 0.15, name
