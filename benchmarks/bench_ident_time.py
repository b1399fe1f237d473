"""Benchmark of the time-domain stage on simulator flights (sensor noise, light turbulence), printing figures.

Targets (issue 5):
  1. E' of the 9-state model within 15 % (relative Frobenius norm) of linearize()'s, both methods, from
     <= 5 minutes of gust-injection flight; prediction TIC on a held-out gust flight.
  2. Grey-box output error recovers k_beta, Lock number, k_lat, k_lon within 5 % and ge_scale within 10 %,
     truth inside 2 CR bounds; converges in < 60 s on 2 minutes of flight.
  3. Verification TIC of the identified 9-state model on doublet flights <= 0.25.
E' is fitted with second-order wind terms (the default); the linear fits are printed as baselines.
Baselines measured in the same run: E' = 0 and the physical E' for the held-out prediction, the
physical (un-identified) model for verification, and a single nonlinear simulation of the grey-box
flight for its timing.

Run: python benchmarks/bench_ident_time.py   (about 12 minutes on a shared 2-core machine)
     python benchmarks/bench_ident_time.py --gust   (the E' part only, about 9 minutes: the baselines run too)
     python benchmarks/bench_ident_time.py --only greybox|verify|gust   (one part; comma-separated for several)
     python benchmarks/bench_ident_time.py --only gust-seeds   (opt-in, about 15 minutes: the E' designs with the
         development seeds 31-34 and the held-out seeds 51-58, counts "k of n within 15 %" per method)
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np

from heliid.cli._identify_time import OE_WINDOW_S
from heliid.ident.greybox import GreyBox
from heliid.ident.ground_effect import fit_ground_effect
from heliid.ident.gust import (
    PREFILTER_HZ,
    body_wind,
    default_free,
    fit_e_frequency,
    fit_e_time,
    relative_frobenius,
    series_actuators,
    wind_excitation,
)
from heliid.ident.structures import get_structure
from heliid.ident.time import OutputError
from heliid.ident.verify import flight_table, verify
from heliid.model import HelicopterParams, trim
from heliid.model.linearize import linearize
from heliid.sim import manoeuvres, simulate, wind
from heliid.sim.wind import WindField

P = HelicopterParams.paper()
LIGHT_W20 = 7.7  # MIL-F-8785C "light" wind at 20 ft


def combined(gust: WindField, T: float, seed: int, height: float) -> WindField:
    d = wind.dryden(w20_m_s=LIGHT_W20, height_m=height, duration_s=T, seed=seed + 100)
    n = min(len(gust.values), len(d.values))
    return WindField("gust+dryden", gust.description + " + light Dryden", gust.dt, gust.values[:n] + d.values[:n],
                     True, gust.segments)


def gust_flight(seed: int, T: float, kind: str, toward: float, peak: float):
    g = wind.gust_test(kind, duration_s=T, seed=seed, toward_deg=toward, peak_m_s=peak)
    r = simulate(P, manoeuvres.hover(T), wind=combined(g, T, seed, 5.0), seed=seed)
    assert r.failure is None, r.failure
    return r.to_flight()


GUST_DESIGNS = {
    # the paper's fan: steps blowing across the nose (side wind), plus a speed sweep along it
    "steps across + sweep along the nose": (("steps", 90.0), ("sweep", 0.0)),
    # design advice: both flights sweep the fan along the nose. The side wind then stays near zero (light
    # turbulence only): E[r,v_wind] (tail rotor) is 25 % steeper at 2-3 m/s of side wind than in hover
    "two sweeps along the nose": (("sweep", 0.0), ("sweep", 0.0)),
}


def bench_gust(model, E_true, peak: float, design: str = "steps across + sweep along the nose") -> None:
    (k1, d1), (k2, d2) = GUST_DESIGNS[design]
    fl = [gust_flight(11, 150.0, k1, d1, peak), gust_flight(12, 150.0, k2, d2, peak)]
    hold = gust_flight(13, 100.0, "steps", 45.0, peak)
    u0 = model.trim["u"]
    absolute = [body_wind(flight_table(f)) for f in fl]
    ex = wind_excitation(absolute, model.inputs)  # on the measured wind, conditioned on the controls
    tabs = [t.assign(**{i: t[i] - u0[i] for i in model.inputs}) for t in absolute]  # the default: measured wind
    rel = [body_wind(flight_table(f), relative=True) for f in fl]  # the former default (baselines)
    rel = [t.assign(**{i: t[i] - u0[i] for i in model.inputs}) for t in rel]
    rows = [model.outputs.index(o) for o in model.outputs]
    C, D = model.C[rows], model.D[rows]
    free = default_free(model.states, E_true)
    # held entries are held at 0 here (E_hold=None), not at the truth: a held entry counts as its full error.
    # The model stands in for an identified MODEL.json, which keeps the lat/lon/col servos as known series
    # dynamics (structure_definition.series_actuators; its 9 states have them residualised)
    act = series_actuators(model)
    fits, secs = {}, {}
    runs = {"time": (fit_e_time, tabs, {"actuators": act}),
            "frequency": (fit_e_frequency, tabs, {"actuators": act}),
            # the time method before its prefilter (default PREFILTER_HZ, a 0.1 Hz high-pass): unfiltered signals
            # the time method before its second-order wind terms (second_order=False): linear wind terms only
            "time, linear wind terms": (fit_e_time, tabs, {"actuators": act, "second_order": False}),
            "time, unfiltered": (fit_e_time, tabs, {"actuators": act, "prefilter_hz": None}),
            "time, band 0.1-1.91 Hz": (fit_e_time, tabs, {"actuators": act, "prefilter_hz": (0.1, 12.0 / (2 * np.pi))}),
            "time, rates only": (fit_e_time, tabs, {"actuators": act, "outputs": ["p", "q", "r"]}),
            # baselines in the same run: the relative wind; no series servos; the wind as one more MISO input.
            # The last two rows are the methods as they were before (relative wind, no servos, MISO)
            "time, relative wind": (fit_e_time, rel, {"actuators": act}),
            "frequency, relative wind": (fit_e_frequency, rel, {"actuators": act}),
            "frequency, linear wind terms": (fit_e_frequency, tabs, {"actuators": act, "second_order": False}),
            "frequency, no servos": (fit_e_frequency, tabs, {}),
            "time, rel. wind, no servos": (fit_e_time, rel, {"prefilter_hz": None}),
            "frequency, MISO, rel., no servos": (fit_e_frequency, rel, {"conditioning": "miso", "second_order": False})}
    for name, (fun, data, kw) in runs.items():
        t0 = time.perf_counter()
        outs = kw.pop("outputs", model.outputs)  # rates only: the frequency method's outputs
        rr = [model.outputs.index(o) for o in outs]
        fits[name] = fun(model.A, model.B, C[rr], D[rr], data, model.inputs, outs, model.states, free, excitation=ex,
                         **kw)
        secs[name] = time.perf_counter() - t0
    ft, ff = fits["time"], fits["frequency"]
    from heliid.ident.gust import _with_wind_model  # same module family: the prediction model with [B E]

    hdf = body_wind(flight_table(hold))
    tic = {}
    for name, E in (("time", ft.E), ("frequency", ff.E), ("physical E'", E_true), ("E' = 0", 0 * E_true)):
        tic[name] = verify(_with_wind_model(model, E), hdf, window_s=10.0, hold="linear", rate_hz=None).tic_mean
    print(f"\n[1] E' from 300 s of gust-injection flight ({design}, fan peak {peak:g} m/s + light Dryden), A, B held;"
          f" time method prefiltered by default ({PREFILTER_HZ[0]:g} Hz high-pass)")
    print("    excitation (measured body wind, rms below 2 Hz conditioned on the controls): "
          + ", ".join(f"{c} {v['rms_conditioned_m_s']:.2f} m/s{'' if v['excited'] else ' (not excited)'}"
                      for c, v in ex.items()))
    for name, f in fits.items():
        label = name if name in ("time", "frequency") else f"{name} [baseline]"
        print(f"    {label:43s}: rel. Frobenius error {100 * relative_frobenius(f.E, E_true):6.1f} %  (target <= 15 %)"
              f"  [{secs[name]:.1f} s]; held at 0: {', '.join(f'{k} ({v[6:]})' for k, v in f.held.items()) or 'none'}")
    for i, j in free:
        print(f"      E[{model.states[i]:>7},{['u', 'v', 'w'][j]}_wind] truth {E_true[i, j]:+.4f}  time "
              f"{ft.E[i, j]:+.4f} +- {ft.cr[i, j]:.4f}  freq {ff.E[i, j]:+.4f} +- {ff.cr[i, j]:.4f}  (time unfiltered "
              f"{fits['time, unfiltered'].E[i, j]:+.4f}; before: time "
              f"{fits['time, rel. wind, no servos'].E[i, j]:+.4f}, MISO "
              f"{fits['frequency, MISO, rel., no servos'].E[i, j]:+.4f})")
    print("    held-out gust flight (predicted without the servos), mean TIC over phi, theta, p, q, r, psi: "
          + ", ".join(f"{k} {v:.3f}" for k, v in tic.items()))
    print("    time method's second-order terms kept: " + ", ".join(
        f"{n} {v['value']:+.4f} +- {v['cr']:.4f}" for n, v in ft.details["second_order"]["kept"].items()))
    # issue 5's verification (identify --method verify) of the gust-identified MODEL.json on the gust flight not
    # used in the fit: the model driven by the measured body wind through E' (default) against controls only
    fmt = lambda v: f"mean {v.tic_mean:.3f} (r {v.tic['r']:.3f}, p {v.tic['p']:.3f})"  # noqa: E731
    for name, E in (("time", ft.E), ("frequency", ff.E)):
        ident = dataclasses.replace(model, E=E, E_source="gust-identified")
        on, off = verify(ident, hold, window_s=10.0), verify(ident, hold, window_s=10.0, wind=False)
        print(f"    verify, {name} E' on the held-out gust flight (10 s windows, known servos), TIC with the measured "
              f"wind {fmt(on)}; without it [baseline] {fmt(off)}")
    # E' depends on the operating point: the tail rotor and the speed flapping are nonlinear in side wind.
    # The same linearize() at a steady wind of half the fan peak shows what slope the gusts average over.
    E_mid = linearize(P, trim(P, height=5.0, wind_ned=(0.0, peak / 2, 0.0))).reduce("paper9").E
    err_mid = 100 * np.linalg.norm(ft.E[:, 1] - E_mid[:, 1]) / np.linalg.norm(E_mid[:, 1])
    err_0 = 100 * np.linalg.norm(ft.E[:, 1] - E_true[:, 1]) / np.linalg.norm(E_true[:, 1])
    print(f"    for reference, linearize() in a steady {peak / 2:g} m/s side wind: E[p,v] {E_mid[2, 1]:+.4f}, "
          f"E[r,v] {E_mid[6, 1]:+.4f} (zero wind: {E_true[2, 1]:+.4f}, {E_true[6, 1]:+.4f}); time-domain E' "
          f"v-column error against it: {err_mid:.1f} % (against zero wind: {err_0:.1f} %)")
    # the flights' mean wind is not a usable operating point for the truth: E[r,w_wind] has a kink at zero wind
    wn = np.vstack([np.asarray(flight_table(f)[["wind_n", "wind_e", "wind_d"]]) for f in fl]).mean(axis=0)
    E_mean = linearize(P, trim(P, height=5.0, wind_ned=tuple(wn))).reduce("paper9").E
    print(f"    linearize() at the flights' mean wind (NED {wn[0]:+.2f}, {wn[1]:+.2f}, {wn[2]:+.2f} m/s): E[r,w] "
          f"{E_mean[6, 2]:+.4f} (zero wind {E_true[6, 2]:+.4f}); error against it: time "
          f"{100 * relative_frobenius(ft.E, E_mean):.1f} %, frequency {100 * relative_frobenius(ff.E, E_mean):.1f} %")


DEV_PAIRS = ((31, 32), (33, 34))  # seeds the E' methods were developed on (with the benchmark's 11-12)
HELD_OUT_PAIRS = ((51, 52), (53, 54), (55, 56), (57, 58))  # never looked at while developing the second-order terms
SEED_CELLS = ((3.0, "steps across + sweep along the nose"), (1.5, "steps across + sweep along the nose"),
              (3.0, "two sweeps along the nose"))


def bench_gust_seeds(model, E_true, sets=(("development", DEV_PAIRS), ("held-out", HELD_OUT_PAIRS))) -> None:
    """The three E' designs flown with other seeds: are the methods robust to the weather? Development seeds
    31-34 and held-out seeds 51-58 (not looked at during development), counted separately."""
    u0 = model.trim["u"]
    free = default_free(model.states, E_true)
    act = series_actuators(model)
    print("\n[1c] E' designs with other seeds (300 s each; rel. Frobenius error vs linearize() at the hover trim, "
          "target <= 15 %); 'time' / 'frequency' = the defaults (second-order wind terms; time: 0.1 Hz "
          "high-pass), 'linear' = the former defaults [baselines, same run]; second truth for diagnosis only: "
          "linearize() at the flights' mean wind ('@mean')")
    for label, pairs in sets:
        ok: dict[str, list[bool]] = {"time": [], "time, linear [baseline]": [], "frequency": [],
                                     "frequency, linear [baseline]": []}
        t0 = time.perf_counter()
        for s1, s2 in pairs:
            for peak, design in SEED_CELLS:
                (k1, d1), (k2, d2) = GUST_DESIGNS[design]
                fl = [gust_flight(s1, 150.0, k1, d1, peak), gust_flight(s2, 150.0, k2, d2, peak)]
                absolute = [body_wind(flight_table(f)) for f in fl]
                ex = wind_excitation(absolute, model.inputs)
                tabs = [t.assign(**{i: t[i] - u0[i] for i in model.inputs}) for t in absolute]
                args = (model.A, model.B, model.C, model.D, tabs, model.inputs, model.outputs, model.states, free)
                fits = {"time": fit_e_time(*args, excitation=ex, actuators=act),
                        "time, linear [baseline]": fit_e_time(*args, excitation=ex, actuators=act, second_order=False),
                        "frequency": fit_e_frequency(*args, excitation=ex, actuators=act),
                        "frequency, linear [baseline]": fit_e_frequency(*args, excitation=ex, actuators=act,
                                                                        second_order=False)}
                wn = np.vstack([np.asarray(flight_table(f)[["wind_n", "wind_e", "wind_d"]]) for f in fl]).mean(axis=0)
                E_mean = linearize(P, trim(P, height=5.0, wind_ned=tuple(wn))).reduce("paper9").E
                for k, f in fits.items():
                    ok[k].append(relative_frobenius(f.E, E_true) <= 0.15)
                kept = fits["time"].details["second_order"]["kept"]
                err = {k: (100 * relative_frobenius(f.E, E_true), 100 * relative_frobenius(f.E, E_mean)) for k, f in
                       fits.items()}
                print(f"    {label} seeds {s1}-{s2}, {design}, {peak:g} m/s (mean wind N {wn[0]:+.2f}, E {wn[1]:+.2f} "
                      "m/s): " + "; ".join(f"{k} {err[k][0]:.1f} % (E[r,v] {f.E[6, 1]:+.2f}, @mean {err[k][1]:.1f} %)"
                                           for k, f in fits.items())
                      + f"; truth E[r,v] {E_true[6, 1]:+.2f}, @mean {E_mean[6, 1]:+.2f}; second-order terms kept: "
                      + (", ".join(f"{n} {v['value']:+.3f}" for n, v in kept.items()) or "none"))
        print(f"    {label} seeds ({len(ok['time'])} seed-design cells, {time.perf_counter() - t0:.0f} s): "
              + ", ".join(f"{k} {sum(v)} of {len(v)} within 15 %" for k, v in ok.items()))


def bench_gust_hover(peak: float = 1.5) -> None:
    """E' of the full hover model (u, v, w states: absolute wind, no relative-wind substitution), time method."""
    from heliid.ident.gust import identify_gust

    linh = linearize(P, trim(P, height=5.0)).reduce("hover")
    fl = [gust_flight(11, 150.0, "steps", 90.0, peak), gust_flight(12, 150.0, "sweep", 0.0, peak)]
    print(f"\n[1b] E' of the 12-state hover model, same 300 s ({peak:g} m/s fan)")
    for meth in ("time", "frequency"):
        t0 = time.perf_counter()
        res = identify_gust(linh.to_model(), fl, E_physical=linh.E, methods=(meth,))
        f = res.fits[meth]
        print(f"    {meth} method: rel. Frobenius error {100 * relative_frobenius(f.E, linh.E):.1f} % "
              f"[{time.perf_counter() - t0:.1f} s]; held (at the physical = true value, so they flatter this "
              f"figure): {', '.join(f.held) or 'none'}")


def greybox_flight(seed: int = 5, wind_seed: int = 7, timing: list | None = None):
    """2 min: take-off, 0.65 m hover with multisines in all axes, landing; light Dryden logged by the anemometer."""
    prof = manoeuvres.paper_profile(120.0)
    ms = manoeuvres.multisine("all", duration_s=120.0, period_s=20.0, height_m=0.65)
    t = np.arange(int(round(120.0 / ms.excitation_dt))) * ms.excitation_dt
    gate = ((t > 22) & (t < 108)).astype(float)
    man = dataclasses.replace(prof, excitation=ms.excitation[: len(t)] * gate[:, None],
                              excitation_dt=ms.excitation_dt, name="paper_profile+multisine")
    dry = wind.dryden(w20_m_s=LIGHT_W20, height_m=0.65, duration_s=120.0, seed=wind_seed)
    dry = dataclasses.replace(dry, anemometer=True)  # the anemometer logs it (with its noise)
    t0 = time.perf_counter()
    r = simulate(P, man, wind=dry, seed=seed)
    if timing is not None:
        timing.append(time.perf_counter() - t0)
    assert r.failure is None, r.failure
    return r.to_flight()


def bench_greybox() -> None:
    timing: list[float] = []
    f = greybox_flight(timing=timing)
    t_sim = timing[0]
    names = ["k_beta", "lock_number", "k_lat", "k_lon", "ge_scale"]
    p0 = P.replace(k_beta=P.k_beta * 1.2, lock_number=P.lock_number * 0.85, k_lat=P.k_lat * 1.1,
                   k_lon=P.k_lon * 0.9, ge_scale=P.ge_scale * 0.7)
    gb = GreyBox(p0, names=names, outputs=("phi", "theta", "p", "q", "r", "az"), max_iter=10)
    t0 = time.perf_counter()
    res = gb.fit([f], segments=[[(3.0, 110.0)]])
    t_fit = time.perf_counter() - t0
    truth = np.array([getattr(P, n) for n in names])
    print(f"\n[2] grey-box output error on 2 min (take-off, 0.65 m hover with multisines, landing; light Dryden "
          f"logged by the anemometer), start 10-30 % off, {res.n_windows} windows of 2 s")
    for n, v, tr, c in zip(names, res.values, truth, res.cr):
        lim = 10 if n == "ge_scale" else 5
        print(f"    {n:12s} {v:9.4f}  truth {tr:9.4f}  error {100 * (v - tr) / tr:+6.2f} % (<= {lim} %)  "
              f"|error|/CR {abs(v - tr) / c:5.2f} (<= 2)")
    print(f"    converged: {res.converged} in {res.iterations} iterations; wall time {t_fit:.1f} s "
          f"(target < 60 s; {t_fit / 60:.2f} of it); one simulation of the flight: {t_sim:.2f} s "
          f"(ratio {t_fit / t_sim:.0f}x)")
    # baselines in the same run: the windows' initial height and velocity from the GPS as logged (smoothed over
    # 0.1 s, the method before the flight-path reconstruction), and the other CR bounds of the same fit
    t0 = time.perf_counter()
    base = GreyBox(p0, names=names, outputs=("phi", "theta", "p", "q", "r", "az"), max_iter=10,
                   flight_path=False).fit([f], segments=[[(3.0, 110.0)]])
    t_base = time.perf_counter() - t0
    print(f"    baseline, GPS as logged (no flight-path reconstruction) [{t_base:.1f} s]: "
          + ", ".join(f"{n} {100 * (v - tr) / tr:+.2f} % ({abs(v - tr) / c:.2f} CR)"
                      for n, v, tr, c in zip(names, base.values, truth, base.cr_by("morelli"))) + " (Morelli CR)")
    print("    |error|/CR of the fit above by other bounds: "
          + "; ".join(f"{m} " + " ".join(f"{abs(v - tr) / c:.2f}" for v, tr, c in zip(res.values, truth, res.cr_by(m)))
                      for m in ("fisher", "morelli")))
    ge = fit_ground_effect([f], P.replace(ge_scale=0.7))
    print(f"    ground_effect.fit_ground_effect on the same flight: ge_scale {ge.ge_scale:.3f} +- {ge.cr:.3f} "
          f"(truth 1.000), thrust ratio at z/R {ge.table[1]['z_over_R_low']:.2f}-{ge.table[1]['z_over_R_high']:.2f}: "
          f"measured {ge.table[1]['ratio_measured']:.3f}, model {ge.table[1]['ratio_model']:.3f}")


def bench_greybox_calibration(n: int = 6) -> None:
    """Are the CR bounds honest? The same design flown with n other noise and turbulence seeds: the rms over the
    seeds of error/CR should be near 1 (and |error|/CR <= 2 in about 95 % of the cases)."""
    names = ["k_beta", "lock_number", "k_lat", "k_lon", "ge_scale"]
    p0 = P.replace(k_beta=P.k_beta * 1.2, lock_number=P.lock_number * 0.85, k_lat=P.k_lat * 1.1,
                   k_lon=P.k_lon * 0.9, ge_scale=P.ge_scale * 0.7)
    truth = np.array([getattr(P, n) for n in names])
    z = {"window": [], "morelli": [], "fisher": []}
    err = []
    t0 = time.perf_counter()
    for seed in range(1, n + 1):
        f = greybox_flight(seed, seed + 50)
        res = GreyBox(p0, names=names, outputs=("phi", "theta", "p", "q", "r", "az"), max_iter=10).fit(
            [f], segments=[[(3.0, 110.0)]])
        err.append(100 * (res.values - truth) / truth)
        for m in z:
            z[m].append((res.values - truth) / res.cr_by(m))
    err = np.array(err)
    print(f"\n[2b] CR calibration: the grey-box design with {n} other seeds (noise, turbulence) "
          f"[{time.perf_counter() - t0:.0f} s]")
    print("    error % mean (sd):  " + ", ".join(f"{nm} {m:+.2f} ({s:.2f})"
                                             for nm, m, s in zip(names, err.mean(0), err.std(0))))
    print("    max |error| %:      " + ", ".join(f"{nm} {m:.2f}" for nm, m in zip(names, np.abs(err).max(0))))
    for m, zz in z.items():
        zz = np.array(zz)
        print(f"    {m:8s} CR: rms error/CR " + ", ".join(f"{nm} {v:.2f}" for nm, v in
                                                      zip(names, np.sqrt(np.mean(zz ** 2, 0))))
              + f"; cases with |error|/CR > 2: {int((np.abs(zz) > 2).sum())} of {zz.size}")


def _identify_9state(lin9, tp, ms, servos: bool, delay_grid=(0.0, 0.02, 0.04), window_s: float = OE_WINDOW_S):
    """The 9-state model by output error on the multisine flight ``ms``, started from the physical values.

    servos: simulate the structure's known series servos (lat, lon, col), as the frequency-domain fit does
    and as MODEL.json records them; False is the former bench (servos ignored, delays at the structure's
    0.02 s start value). Output error holds the input delays (whole samples, 20 ms at 50 Hz), so with the
    servos they are chosen on a grid by the maximum-likelihood criterion sum(log R)."""
    from heliid.ident.model_file import IdentifiedModel

    st0 = get_structure("paper9", params=P, linear=lin9)
    if not servos:
        st0 = dataclasses.replace(st0, actuators={})
        delay_grid = (0.02,)
    tab = flight_table(ms)
    best = None
    for tau in delay_grid:
        st = st0.with_values({q.name: tau for q in st0.params if q.delay_of is not None})
        st = st.with_free([q.name for q in st.params if q.free and q.delay_of is None])  # delays held
        u0 = np.array([tp.to_dict()["u"][i] for i in st.inputs])
        t0 = time.perf_counter()
        oe = OutputError(st, window_s=window_s).fit(np.asarray(tab["time"]), np.asarray(tab[list(st.inputs)]) - u0,
                                              np.asarray(tab[list(st.outputs)]))
        crit = float(np.sum(np.log(oe.R)))
        if best is None or crit < best[0]:
            best = (crit, tau, st, oe, time.perf_counter() - t0)
    _, tau, st, oe, t_oe = best
    A, B, C, D = oe.matrices
    sd = {"series_actuators": {u: list(v) for u, v in st.actuators.items()}}
    ident = IdentifiedModel(A=A, B=B, C=C, D=D, states=list(st.states), inputs=list(st.inputs),
                            outputs=list(st.outputs), trim=tp.to_dict(), extra={"structure_definition": sd},
                            input_delay_s=dict(zip(st.inputs, map(float, st.delays(st.values_with(oe.theta))))))
    return ident, oe, tau, t_oe, sd


def bench_verify(lin9, tp, n_sequences: int = 8) -> None:
    from heliid.sim.verification_flights import VERIFICATION_AMPLITUDE, doublet_sequence

    # identify the 9-state model by output error on a multisine flight, verify it on doublets not used
    ms = simulate(P, manoeuvres.multisine("all", duration_s=60.0, height_m=5.0),
                  wind=wind.dryden(w20_m_s=LIGHT_W20, height_m=5.0, duration_s=60.0, seed=21), seed=21).to_flight()
    ident, oe, tau, t_oe, sd = _identify_9state(lin9, tp, ms, servos=True)
    ident0, oe0, _, _, _ = _identify_9state(lin9, tp, ms, servos=False, window_s=5.0)  # the former bench, same run
    phys = lin9.to_model()
    phys_s = lin9.to_model()
    phys_s.extra["structure_definition"] = sd  # the true linearization with the same known servos
    outs = list(ident.outputs)
    fmt = lambda v: " ".join(f"{o} {v.tic[o]:.3f}" for o in v.outputs)  # noqa: E731
    print(f"\n[3] verification on flights not used for identification (light Dryden, unmeasured); 9-state model by "
          f"output error on a 60 s multisine with the known series servos in {OE_WINDOW_S:g} s windows (as "
          f"`identify --method time`), delays {1000 * tau:.0f} ms (ML over 0/20/40 ms) ({oe.iterations} iterations, "
          f"{t_oe:.1f} s); the former bench: no servos, 20 ms, 5 s windows")
    print("    identified vs physical (B_lat, A_lon are k_lat, k_lon over tau_mr): "
          + ", ".join(f"{n} {v:.4g} ({v0:.4g})" for n, v, v0 in zip(oe.names, oe.theta,
                                                                   get_structure("paper9", params=P,
                                                                                 linear=lin9).free_vector())))
    print("    (a) single-axis doublets (manoeuvres.doublet, default amplitudes), TIC per output; max over outputs")
    for k, axis in enumerate(("lat", "lon", "ped")):
        d = simulate(P, manoeuvres.doublet(axis, duration_s=15.0), seed=30 + k,
                     wind=wind.dryden(w20_m_s=LIGHT_W20, height_m=5.0, duration_s=15.0, seed=40 + k)).to_flight()
        for win in (None, 5.0):
            vi = verify(ident, d, window_s=win)
            vp = verify(phys_s, d, outputs=outs, window_s=win)
            v0 = verify(ident0, d, window_s=win, actuators=None)
            vq = verify(phys, d, outputs=outs, window_s=win, actuators=None)
            print(f"      {axis} (window {win or 'whole 15'} s): identified {fmt(vi)} | max {max(vi.tic.values()):.3f}"
                  f" (target <= 0.25); physical with servos {fmt(vp)} | max {max(vp.tic.values()):.3f}; white "
                  f"residuals {int(vi.residuals.white.sum())}/{len(vi.outputs)}")
            print(f"        baseline (former bench: no servos, delays 0.02 s): identified max "
                  f"{max(v0.tic.values()):.3f}, physical max {max(vq.tic.values()):.3f}")
    amps = ", ".join(f"{a} {VERIFICATION_AMPLITUDE[a]:g}" for a in ("lat", "lon", "ped"))
    print(f"    (b) verification flights: a doublet in each axis in sequence (verification_flights.doublet_sequence: "
          f"{amps} rad, 0.5 s pulses, 3 s rests), {n_sequences} flights (seeds), the model driven by all "
          "measured controls, TIC per output over the whole record")
    rows = {"identified": [], "physical with servos": [], "baseline identified": [], "identified, whole record": [],
            "physical, whole record": []}
    for k in range(n_sequences):
        man = doublet_sequence()
        d = simulate(P, man, seed=50 + k, wind=wind.dryden(w20_m_s=LIGHT_W20, height_m=5.0,
                                                           duration_s=man.duration_s, seed=60 + k)).to_flight()
        for win in (5.0, None):
            vi = verify(ident, d, window_s=win)
            vp = verify(phys_s, d, outputs=outs, window_s=win)
            v0 = verify(ident0, d, window_s=win, actuators=None)
            if win == 5.0:
                rows["identified"].append([vi.tic[o] for o in outs])
                rows["physical with servos"].append([vp.tic[o] for o in outs])
                rows["baseline identified"].append([v0.tic[o] for o in outs])
                if k < 3:
                    print(f"      flight {k} ({man.duration_s:.0f} s, 5 s windows): identified {fmt(vi)} | max "
                          f"{max(vi.tic.values()):.3f}; physical {fmt(vp)} | max {max(vp.tic.values()):.3f}")
            else:
                rows["identified, whole record"].append([vi.tic[o] for o in outs])
                rows["physical, whole record"].append([vp.tic[o] for o in outs])
            if win is None and k < 3:
                print(f"      flight {k} (whole record): identified max {max(vi.tic.values()):.3f} "
                      f"({max(vi.tic, key=vi.tic.get)}); physical max {max(vp.tic.values()):.3f}")
    # the same flights with manoeuvres.doublet's sequence (default amplitudes: lon 0.02; 4 s of hover between
    # doublets): TIC rises with the share of the record in which only the unmeasured turbulence moves theta
    rows["identified, manoeuvres.doublet seq."] = []
    rows["physical, manoeuvres.doublet seq."] = []
    for k in range(n_sequences):
        man = manoeuvres.doublet(["lat", "lon", "ped"])
        d = simulate(P, man, seed=50 + k, wind=wind.dryden(w20_m_s=LIGHT_W20, height_m=5.0,
                                                           duration_s=man.duration_s, seed=60 + k)).to_flight()
        rows["identified, manoeuvres.doublet seq."].append([verify(ident, d, window_s=5.0).tic[o] for o in outs])
        rows["physical, manoeuvres.doublet seq."].append([verify(phys_s, d, outputs=outs, window_s=5.0).tic[o]
                                                          for o in outs])
    # (c) the whole identified model of eq. 18: A, B by output error (above), E' from the gust-injection flights
    # (1.5 m/s fan: side steps and a sweep along the nose, 300 s) with A, B held at those identified values;
    # verified on the same doublet sequences flown with the anemometer logging the light turbulence, the
    # model driven by the measured controls and the measured body wind (verify's default for a model with E')
    from heliid.ident.gust import identify_gust

    t0 = time.perf_counter()
    gres = identify_gust(ident, [gust_flight(11, 150.0, "steps", 90.0, 1.5), gust_flight(12, 150.0, "sweep", 0.0, 1.5)],
                         methods=("time",))
    ident_e = gres.apply(ident)
    e_rows = [ident_e.states.index(x) for x in lin9.states]  # the 9 states (the model also holds the tail servo)
    phys_e = dataclasses.replace(phys_s, E=lin9.E, E_source="physical")
    print(f"    (c) the same doublet sequences with the anemometer on; the identified model with E' from the gust "
          f"flights (time method, A, B held at the identified values, {time.perf_counter() - t0:.0f} s; rel. "
          f"Frobenius error against linearize() {100 * relative_frobenius(ident_e.E[e_rows], lin9.E):.1f} %), "
          "driven by the measured wind as well")
    for label in ("identified + E', measured wind", "identified + E', wind off", "physical + E', measured wind"):
        rows[label] = []
    for k in range(n_sequences):
        man = doublet_sequence()
        dw = dataclasses.replace(wind.dryden(w20_m_s=LIGHT_W20, height_m=5.0, duration_s=man.duration_s,
                                             seed=60 + k), anemometer=True)
        d = simulate(P, man, seed=50 + k, wind=dw).to_flight()
        vw = verify(ident_e, d, window_s=5.0)
        assert vw.disturbances, "the measured wind was not used"
        rows["identified + E', measured wind"].append([vw.tic[o] for o in outs])
        rows["identified + E', wind off"].append([verify(ident_e, d, window_s=5.0, wind=False).tic[o] for o in outs])
        rows["physical + E', measured wind"].append([verify(phys_e, d, outputs=outs, window_s=5.0).tic[o]
                                                     for o in outs])
    for k, axis in enumerate(("lat", "lon", "ped")):  # the single-axis doublets of (a), anemometer on
        dw = dataclasses.replace(wind.dryden(w20_m_s=LIGHT_W20, height_m=5.0, duration_s=15.0, seed=40 + k),
                                 anemometer=True)
        d = simulate(P, manoeuvres.doublet(axis, duration_s=15.0), seed=30 + k, wind=dw).to_flight()
        vw, vp = verify(ident_e, d, window_s=5.0), verify(phys_e, d, outputs=outs, window_s=5.0)
        print(f"      single {axis} doublet (5 s windows), identified + E', measured wind: {fmt(vw)} | max "
              f"{max(vw.tic.values()):.3f} (target <= 0.25); physical + E': max {max(vp.tic.values()):.3f}")
    for name, r in rows.items():
        r = np.array(r)
        label = f"{name:36s}" + ("" if "whole" in name else " (5 s windows)")
        print(f"      {label}: mean TIC " + " ".join(f"{o} {v:.3f}" for o, v in zip(outs, r.mean(0)))
              + f"; max over outputs per flight: mean {r.max(1).mean():.3f}, worst {r.max():.3f}; flights with max "
              f"> 0.25: {int((r.max(1) > 0.25).sum())} of {len(r)}")


def main() -> None:
    t_all = time.perf_counter()
    tp = trim(P, height=5.0)
    lin9 = linearize(P, tp).reduce("paper9")
    model = lin9.to_model()  # A, B held: the physical linearization stands in for identified values here
    # ... with the series servos an identified MODEL.json names (the paper9 structure's known actuators)
    model.extra["structure_definition"] = {"series_actuators": {
        u: list(v) for u, v in get_structure("paper9", params=P).actuators.items()}}
    parts = {"gust", "greybox", "verify"}
    if "--gust" in sys.argv:  # the E' part only (former switch)
        parts = {"gust"}
    if "--only" in sys.argv:  # --only greybox|verify|gust (comma-separated for several)
        k = sys.argv.index("--only")
        parts = set(sys.argv[k + 1].split(",")) if k + 1 < len(sys.argv) else set()
        bad = parts - {"gust", "greybox", "verify", "gust-seeds"}
        if bad or not parts:
            sys.exit("--only takes gust, gust-seeds, greybox or verify (comma-separated), got "
                     f"{', '.join(sorted(bad)) or 'none'}")
    if "gust" in parts:
        for peak in (3.0, 1.5):
            bench_gust(model, lin9.E, peak)
        bench_gust(model, lin9.E, 3.0, "two sweeps along the nose")
        bench_gust_hover()
    if "gust-seeds" in parts:  # opt-in (about 15 minutes): the E' designs with other seeds, held-out seeds too
        bench_gust_seeds(model, lin9.E)
    if "greybox" in parts:
        bench_greybox()
        bench_greybox_calibration()
    if "verify" in parts:
        bench_verify(lin9, tp)
    print(f"\ntotal {time.perf_counter() - t_all:.0f} s")


if __name__ == "__main__":
    main()
