"""identify_freq end to end on a simulated sweep flight (known truth from linearize()), and the MODEL.json it
writes: round trip through load_model, control.StateSpace, covariance sampling."""

import numpy as np
import pytest

from heliid.ident import FRF, IdentifiedModel, find_sweeps, identify_freq, load_model
from heliid.ident.structures import paper9

ROTOR = ("L_b", "M_a", "inv_tau", "B_lat", "A_lon")


def sweep_flight(seed=1, per_axis_s=60.0):
    """About 4 minutes: Tischler sweeps 0.2-5 Hz on all four axes, stabilizer on, default sensor noise.

    60 s per axis: a 0.2 Hz sweep needs records of several of its 5 s periods (Tischler's 60-90 s). The
    30 s sweeps flown before drew much of their low-frequency information from the stabilizer's GPS-noise
    heave shake; on the quiet (navigation filter) stabilizer they left inv_tau 11 % off."""
    from heliid.model import HelicopterParams
    from heliid.sim import simulate
    from heliid.sim.manoeuvres import tischler_sweep

    p = HelicopterParams.paper()
    man = tischler_sweep(axis="all", f_min_hz=0.2, f_max_hz=5.0, duration_s=per_axis_s)
    res = simulate(p, man, seed=seed, dt=2.5e-3)
    assert not res.failed, res.failure
    return p, res.to_flight()


@pytest.fixture(scope="module")
def identified():
    from heliid.model import linearize, trim
    from heliid.sim.manoeuvres import SWEEP_HEIGHT_M

    p, flight = sweep_flight()
    lin = linearize(p, trim(p, height=SWEEP_HEIGHT_M))  # truth: the full model's entries (servo states kept)
    truth = {q.name: q.value for q in paper9(linear=lin, params=p).params}
    return p, flight, truth, identify_freq([flight], "paper9", params=p, truth=truth)


def test_sweeps_found_from_markers(identified):
    _, flight, _, res = identified
    assert [d["axis"] for d in res.records] == ["lat", "lon", "ped", "col"]
    assert [(d["t_start"], d["t_end"]) for d in res.records] == [
        (s["t_start"], s["t_end"]) for s in flight.segments if s["kind"] == "sweep"]


def test_sweep_detection_without_markers():
    """Unmarked log: a chirp on delta_lon over actuator noise is found on that axis, in its span."""
    import pandas as pd

    from heliid.logs.flight import Flight

    rng = np.random.default_rng(0)
    dt = 0.01
    t = np.arange(0, 90, dt)
    cols = {"time": t}
    for k, n in enumerate(["delta_lat", "delta_lon", "delta_ped", "delta_col"]):
        cols[n] = 0.05 * k + 0.003 * rng.standard_normal(len(t))
    on = (t >= 20) & (t < 60)
    tt = t[on] - 20
    f = 0.2 * (3.0 / 0.2) ** (tt / 40)  # exponential 0.2 -> 3 Hz
    cols["delta_lon"][on] += 0.02 * np.sin(2 * np.pi * np.cumsum(f) * dt)
    fl = Flight({"uniform": pd.DataFrame(cols)}, {}, [])
    found = find_sweeps(fl)
    assert [d["axis"] for d in found] == ["lon"]
    assert 18 <= found[0]["t_start"] <= 23 and 50 <= found[0]["t_end"] <= 62 and found[0]["detected"]
    assert find_sweeps(Flight({"uniform": pd.DataFrame({k: (v if k == "time" else v * 0 + 0.1)
                                                         for k, v in cols.items()})}, {}, [])) == []


def test_rotor_parameters_recovered(identified):
    _, _, truth, res = identified
    rows = {r["name"]: r for r in res.model.parameters}
    # within 10 % of the full linearization's entries. Not within a few CR bounds: paper9 has no u, v, and
    # the missing translational coupling biases inv_tau by ~3 % and the others by up to ~1.5 % on this flight
    # (seeds 1-5) while their CR bounds are 0.5-0.7 % (docs/identification-freq.md, benchmark)
    for name in ROTOR:
        r = rows[name]
        assert r["free"], name
        assert abs(r["value"] - truth[name]) <= 0.10 * abs(truth[name]), (name, r["value"], truth[name])
    # the reduction leaves only acceptable parameters
    free = [r for r in res.model.parameters if r["free"]]
    assert all(r["cr_percent"] <= 20 and r["insensitivity_percent"] <= 10 for r in free)
    log = res.log
    assert log[0]["dropped"] is None and all(e["dropped"] for e in log[1:])
    assert res.fit.J_ave <= log[0]["J_ave"] * 5  # dropping parameters may cost some fit, not a collapse


def _response(A, B, C, D, w):
    X = np.linalg.solve(1j * w[:, None, None] * np.eye(len(A))[None] - A[None],
                        np.broadcast_to(B, (len(w),) + B.shape).astype(complex))
    return C[None] @ X + D[None]


def test_fitted_response_and_exported_model(identified):
    _, _, _, res = identified
    s, m = res.fit.structure, res.model
    w = res.frf.freq_rad_s
    # the fit's response is the structure's state space (hidden tail servo included), delays, series servos
    tau = s.delays()
    T = _response(*s.state_space(), w) * (np.exp(-1j * np.outer(w, tau)) * s.actuator_response(w))[:, None, :]
    rows = [s.outputs.index(o) for o in res.frf.outputs]
    np.testing.assert_allclose(res.fit.response(), T[:, rows, :], rtol=1e-8, atol=1e-12)
    # MODEL.json holds the 9 states of eq. 19: the hidden servo residualized, which keeps the low-frequency
    # response (singular perturbation) and the delays
    assert m.states == ["phi", "theta", "p", "q", "a_s", "b_s", "r", "yaw_int", "psi"]
    assert [m.input_delay_s[u] for u in m.inputs] == list(tau)
    wl = np.array([0.05, 0.1])
    # (atol: pairs with no path, e.g. phi/delta_lon through ~1e-18 couplings, are zero on both sides)
    np.testing.assert_allclose(_response(m.A, m.B, m.C, m.D, wl), _response(*s.state_space(), wl), rtol=0.02,
                               atol=1e-12)


def test_model_json_round_trip_and_sampling(identified, tmp_path):
    _, _, _, res = identified
    path = res.model.save(tmp_path / "MODEL.json")
    m = load_model(path)
    assert isinstance(m, IdentifiedModel) and m.structure == "paper9" and m.source == "identified"
    for k in ("A", "B", "C", "D"):
        np.testing.assert_array_equal(getattr(m, k), getattr(res.model, k))
    assert m.states == res.model.states and m.inputs == res.model.inputs
    assert m.input_delay_s == res.model.input_delay_s
    assert [p["name"] for p in m.parameters] == [p["name"] for p in res.model.parameters]
    frf = FRF.from_dict(m.extra["frf"])
    np.testing.assert_allclose(frf.response, res.frf.response)
    assert m.extra["provenance"]["settings"]["structure"] == "paper9"
    assert {p["output"] + "/" + p["input"] for p in m.extra["fit"]["pairs"]} == set(res.fit.cost)
    sys = m.to_statespace()
    np.testing.assert_allclose(sys.A, m.A)
    # sampling: the covariance-drawn entries have the stated mean and covariance
    names = m.covariance["names"]
    cov = np.asarray(m.covariance["matrix"])
    draws = m.sample(4000, rng=7)
    # every entry a free parameter occupies moves by sum_k scale_k (theta_k - value_k) (parameters may share
    # an entry, e.g. N_r and the residualized tail servo's N_servo both sit in r/r): the drawn entries have
    # mean = the model's entry and covariance S cov S^T, S the entries' scales
    entries = sorted({(e["matrix"], e["row"], e["col"]) for e in m.parameter_map if e["parameter"] in names})
    S = np.zeros((len(entries), len(names)))
    for e in m.parameter_map:
        if e["parameter"] in names:
            S[entries.index((e["matrix"], e["row"], e["col"])), names.index(e["parameter"])] += e.get("scale", 1.0)
    got = np.array([[getattr(d, mat)[r, c] for mat, r, c in entries] for d in draws])
    base = np.array([getattr(m, mat)[r, c] for mat, r, c in entries])
    sd = np.sqrt(np.diag(S @ cov @ S.T))
    assert np.all(np.abs(got.mean(axis=0) - base) < 4 * sd / np.sqrt(4000))
    np.testing.assert_allclose(got.std(axis=0), sd, rtol=0.06)
    # entries no free parameter occupies do not move
    moving = np.zeros(m.A.shape, bool)
    for e in m.parameter_map:
        if e["matrix"] == "A" and e["parameter"] in names:
            moving[e["row"], e["col"]] = True
    assert all(np.array_equal(d.A[~moving], m.A[~moving]) for d in draws[:20])
    assert np.std([d.A[moving] for d in draws[:50]], axis=0).min() > 0


def test_sweep_records_compensate_sensor_latency_and_floor_the_fit_range():
    """GPS-derived channels logged 50 ms late (flight metadata) are shifted back onto the actuators' time;
    each input's pairs are fitted from twice its sweep's marked f_min."""
    import pandas as pd

    from heliid.ident.freq import sweep_floor_ranges, sweep_records
    from heliid.logs.flight import Flight

    dt, lat = 0.005, 0.05
    t = np.arange(0, 60, dt)
    x = np.sin(2 * np.pi * 0.7 * t) + 0.5 * np.sin(2 * np.pi * 1.9 * t)
    late = np.sin(2 * np.pi * 0.7 * (t - lat)) + 0.5 * np.sin(2 * np.pi * 1.9 * (t - lat))
    cols = {"time": t, "delta_lat": x, "delta_lon": 0 * t, "delta_ped": 0 * t, "delta_col": 0 * t,
            "p": x, "u": late, "phi": late}
    seg = {"kind": "sweep", "axis": "lat", "t_start": 5.0, "t_end": 55.0, "f_min_hz": 0.1}
    fl = Flight({"uniform": pd.DataFrame(cols)}, {"sensors": {"gps_latency_s": lat}}, [seg])
    (rec,), (d,) = sweep_records([fl])
    np.testing.assert_allclose(rec["u"], rec["delta_lat"], atol=1e-9)  # shifted by the GPS latency
    np.testing.assert_allclose(rec["phi"], np.interp(rec["time"], t, late))  # attitude latency: none logged
    assert d["latency_compensated_s"]["gps_s"] == lat and d["f_min_hz"] == 0.1
    (raw,), _ = sweep_records([fl], compensate_latency=False)
    assert np.max(np.abs(raw["u"].to_numpy() - raw["delta_lat"].to_numpy())) > 0.1
    floors = sweep_floor_ranges([d], ["delta_lat", "delta_lon"], ["p", "u"])
    assert floors == {"p/delta_lat": (2 * 2 * np.pi * 0.1, np.inf), "u/delta_lat": (2 * 2 * np.pi * 0.1, np.inf)}


def test_instrument_estimate_is_the_default_on_flights_that_log_the_excitation(identified):
    """The simulator logs its excitation (exc_*): the FRFs are the joint input-output estimate, and paper9's
    fit ranges start at the higher of the sweep floor and the structure's own validity floor."""
    import pandas as pd

    from heliid.errors import IdentificationError
    from heliid.ident.freq import INSTRUMENTS, choose_estimator

    _, flight, _, res = identified
    st = res.model.extra["provenance"]["settings"]
    assert st["frf_estimator"] == "instrument" and res.frf.meta["estimator"] == "instrument"
    assert st["frf_instruments"] == [INSTRUMENTS[u] for u in res.frf.inputs]
    floors = st["structure_valid_from_rad_s"]
    # the yaw loop needs u, v only near the hover speed modes (~0.35 rad/s), below the sweeps
    assert 1.0 < floors["p/delta_lat"] < 5.0 and floors.get("r/delta_ped", 0.0) < 0.5
    for name, (lo, _) in st["fit_ranges_rad_s"].items():
        assert lo >= floors.get(name, 0.0) * 0.999, name
    # without the excitation channels: H1 (auto), or a one-line error when the instrument is demanded
    recs = [pd.DataFrame({"time": np.arange(10) * 0.01, "delta_lat": np.ones(10)})]
    assert choose_estimator(recs, ["delta_lat"])[0] == "H1"
    assert choose_estimator(recs, ["delta_lat"], "H1")[0] == "H1"
    with pytest.raises(IdentificationError, match="no logged excitation for delta_lat"):
        choose_estimator(recs, ["delta_lat"], "instrument")
    recs[0]["exc_lat"] = 0.0  # logged, never moving
    assert choose_estimator(recs, ["delta_lat"])[0] == "H1"
    recs[0].loc[3, "exc_lat"] = 0.01
    assert choose_estimator(recs, ["delta_lat"])[:2] == ("instrument", ["exc_lat"])
    with pytest.raises(IdentificationError, match="estimator must be"):
        choose_estimator(recs, ["delta_lat"], "H2")


def test_paper9_fit_to_the_exact_response_has_no_structural_bias():
    """paper9 fitted to the exact response of the full linearization (python-control, with the command
    hold's half-sample delay), from the benchmark's perturbed prior: what is left is the structure's own
    error inside its validity range (no u, v). With the validity tolerance at 0.05 dB / 0.25 deg the rotor
    and control terms come within 0.25 % of the truth (measured <= 0.20 %); at the former 0.2 dB / 1 deg
    A_lon was +0.59 % and inv_tau +0.47 %, 1.1-1.6 of their CR bounds on the benchmark's noisy flights."""
    import control

    from heliid.ident.frf import frequency_grid
    from heliid.model import HelicopterParams, linearize, trim

    p = HelicopterParams.paper()
    lin = linearize(p, trim(p, height=5.0))
    prior = p.replace(k_beta=p.k_beta * 1.4, lock_number=p.lock_number * 1.25, k_lat=p.k_lat * 0.85,
                      k_lon=p.k_lon * 1.1)
    prior_lin = linearize(prior, trim(prior, height=5.0))
    truth = {q.name: q.value for q in paper9(linear=lin, params=p).params}
    w = frequency_grid(1.0, 28.3, 120)
    inputs, outputs = ["delta_lat", "delta_lon", "delta_ped", "delta_col"], ["p", "q", "r"]
    rows = [lin.states.index(o) for o in outputs]
    C = np.eye(len(lin.states))[rows]
    full = control.ss(lin.A, lin.B, C, np.zeros((len(rows), len(inputs))))
    T = np.transpose(control.frequency_response(full, w).complex, (2, 0, 1)) * np.exp(-1j * w * 2.5e-3)[:, None, None]
    exact = FRF(w, T, np.full(T.shape, 0.99), np.full(T.shape, 0.01), inputs, outputs)
    res = identify_freq([], "paper9", params=prior, linear=prior_lin, frf=exact, sweep_floor_factor=None,
                        reduce=False, pairs=["p/delta_lat", "p/delta_lon", "q/delta_lon", "r/delta_ped"])
    vals = res.fit.values
    for name in ROTOR + ("B_a", "N_servo"):
        err = (vals[name] - truth[name]) / abs(truth[name])
        assert abs(err) < 2.5e-3, (name, err)
