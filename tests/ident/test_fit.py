"""CIFER-cost fits against known truth: analytic FRFs (exact recovery), unstable poles, the cost itself."""

import numpy as np
import pytest

from heliid.ident.fit import cifer_cost, coherence_weight, fit_statespace, fit_transfer_function, select_pairs
from heliid.ident.frf import FRF
from heliid.ident.stats import fit_statistics, reduce_structure
from heliid.ident.structures import paper9


def _frf_from(w, T, inputs, outputs, coh=0.99):
    shape = T.shape
    return FRF(w, T, np.full(shape, coh), np.full(shape, 0.01), inputs, outputs)


def test_cost_definition():
    # 1 dB everywhere at coherence 1 over 20 points: J = 20/20 * 20 * W_coh(1) * 1
    w = np.geomspace(1, 10, 20)
    T = np.ones(20, complex)
    wc = (1.58 * (1 - np.exp(-1.0))) ** 2
    assert coherence_weight(1.0) == pytest.approx(wc)
    assert cifer_cost(T * 10 ** (1 / 20), T, np.ones(20)) == pytest.approx(20 * wc, rel=1e-9)
    # 10 deg everywhere: W_p * 100 per point
    J = cifer_cost(T * np.exp(1j * np.radians(10)), T, np.ones(20))
    assert J == pytest.approx(20 * wc * 0.01745 * 100, rel=1e-9)
    # normalisation to 20 points: doubling the points leaves J unchanged
    assert cifer_cost(np.tile(T, 2) * 1.1, np.tile(T, 2), np.ones(40)) == pytest.approx(
        cifer_cost(T * 1.1, T, np.ones(20)))
    # coherence^2 convention, not coherence^4
    assert coherence_weight(0.5) == pytest.approx((1.58 * (1 - np.exp(-0.5))) ** 2)
    assert w.size == 20


@pytest.mark.parametrize("pole", [-2.0, 0.8])
def test_transfer_function_fit_with_delay_and_unstable_pole(pole):
    w = np.geomspace(0.3, 30, 80)
    s = 1j * w
    num, wn, z, tau = 12.0, 6.0, 0.3, 0.035
    T = num * (s + 3.0) / ((s - pole) * (s**2 + 2 * z * wn * s + wn**2)) * np.exp(-tau * s)
    frf = _frf_from(w, T[:, None, None], ["u"], ["y"])
    tf = fit_transfer_function(frf, "y", "u", num_order=1, den_order=3, delay=True)
    assert tf.cost < 1e-3
    assert tf.delay_s == pytest.approx(tau, abs=1e-4)
    poles = np.sort_complex(tf.poles())
    assert np.any(np.abs(poles - pole) < 1e-3)  # unstable pole kept when it is the truth
    np.testing.assert_allclose(tf.num, [num, 3 * num], rtol=1e-3)


@pytest.mark.parametrize("yaw_servo", [True, False])
def test_statespace_fit_recovers_paper9_from_exact_frf(yaw_servo):
    truth = paper9(actuators=False, yaw_servo=yaw_servo).with_values(
        {"tau_lat": 0.03, "tau_lon": 0.025, "tau_ped": 0.02, "tau_col": 0.02, "L_b": 300.0, "inv_tau": 10.0})
    w = np.geomspace(0.5, 40, 100)
    rows = [truth.outputs.index(o) for o in ("p", "q", "r")]
    T = truth.frequency_response(w, outputs=rows)
    frf = _frf_from(w, T, truth.inputs, ["p", "q", "r"])
    start = {n: v * f for n, v, f in zip(truth.free_names, truth.free_vector(),
                                          np.linspace(0.8, 1.25, len(truth.free_names)))}
    s0 = truth.with_values(start)
    pairs = ["p/delta_lat", "q/delta_lon", "r/delta_ped", "r/delta_col", "p/delta_lon", "q/delta_lat"]
    fit = fit_statespace(frf, s0, pairs)
    assert fit.J_ave < 1e-4
    yaw = ("N_r", "N_servo", "tau_ped") if yaw_servo else ("N_r", "N_ped", "K_a")
    for n in ("L_b", "M_a", "inv_tau", "B_lat", "A_lon", "tau_lat", "tau_lon") + yaw:
        assert fit.values[n] == pytest.approx(truth.param(n).value, rel=1e-3), n
    st = fit_statistics(fit)
    corr = st.correlation
    np.testing.assert_allclose(np.diag(corr), 1.0, atol=1e-9)
    assert np.all(np.isfinite(st.cr))


def test_unstable_bare_airframe_fits():
    """An open-loop unstable model (roll moment against flapping: a real unstable root) is fitted as unstable."""
    truth = paper9(actuators=False).with_values({"L_b": -300.0, "A_b": 3.0, "B_a": -4.0})
    A = truth.state_space()[0]
    assert np.max(np.linalg.eigvals(A).real) > 1e-3
    w = np.geomspace(0.5, 40, 100)
    T = truth.frequency_response(w, outputs=[truth.outputs.index("p"), truth.outputs.index("q")])
    frf = _frf_from(w, T, truth.inputs, ["p", "q"])
    free = ["L_b", "M_a", "inv_tau", "A_b", "B_a", "B_lat", "A_lon", "tau_lat", "tau_lon"]
    s0 = truth.with_free(free).with_values({"A_b": 1.0, "B_a": -1.0, "L_b": -200.0})
    fit = fit_statespace(frf, s0, ["p/delta_lat", "q/delta_lon", "p/delta_lon", "q/delta_lat"])
    assert fit.values["A_b"] == pytest.approx(3.0, rel=1e-3)
    assert fit.values["B_a"] == pytest.approx(-4.0, rel=1e-3)
    assert fit.values["L_b"] == pytest.approx(-300.0, rel=1e-3)
    assert np.max(np.linalg.eigvals(fit.structure.state_space()[0]).real) > 1e-3


def test_pair_selection_and_reduction():
    truth = paper9(actuators=False)
    w = np.geomspace(0.5, 40, 60)
    T = truth.frequency_response(w, outputs=[truth.outputs.index("p"), truth.outputs.index("r")])
    coh = np.full(T.shape, 0.95)
    coh[:, :, 3] = 0.1  # collective never coherent
    frf = FRF(w, T * (1 + 0.01 * np.cos(7 * w))[:, None, None], coh, np.full(T.shape, 0.02), truth.inputs,
              ["p", "r"])
    pairs = select_pairs(frf, None)
    names = {p.name for p in pairs}
    assert "r/delta_col" not in names and "p/delta_lat" in names
    free = ["L_b", "inv_tau", "B_lat", "N_r", "N_servo", "N_col", "tau_lat", "tau_ped", "tau_col"]
    fit = fit_statespace(frf, truth.with_free(free), ["p/delta_lat", "r/delta_ped"])
    st = fit_statistics(fit)
    k = st.names.index("N_col")
    assert not np.isfinite(st.insensitivity_percent[k])  # no fitted pair sees collective
    fit2, st2, log = reduce_structure(fit)
    dropped = [e["dropped"] for e in log if e["dropped"]]
    assert "N_col" in dropped and "tau_col" in dropped
    assert np.all(st2.insensitivity_percent <= 10) and np.all(st2.cr_percent <= 20)
    assert fit2.structure.param("N_col").value == 0.0  # removable derivative -> fixed at zero


def test_default_pair_selection_needs_an_octave_of_coherent_points():
    """120 points over 0.2-40 rad/s: 16 per octave. A pair with 20 coherent points is fitted, one with 12 not."""
    w = np.geomspace(0.2, 40.0, 120)
    coh = np.full((120, 1, 3), 0.3)
    coh[40:60, 0, 0] = 0.9  # 20 points
    coh[40:52, 0, 1] = 0.9  # 12 points
    coh[:, 0, 2] = 0.95
    frf = FRF(w, np.ones((120, 1, 3), complex), coh, np.full(coh.shape, 0.05), ["a", "b", "c"], ["y"])
    assert [p.name for p in select_pairs(frf)] == ["y/a", "y/c"]
    assert [p.name for p in select_pairs(frf, min_points=10)] == ["y/a", "y/b", "y/c"]
