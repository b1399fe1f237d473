"""Frequency-domain identification: accuracy on simulator sweeps and speed against a plain scipy baseline.

Run: ``python benchmarks/bench_ident_freq.py [--scatter N [--scatter-seed S]] [--only speed|accuracy|scatter]``
(prints every figure; nothing is asserted).

Accuracy (issue 4): simulator flights of all four axes (Tischler sweeps, BaselineStabilizer engaged, the
simulator's default sensor noise, light Dryden turbulence), ``paper9`` and ``hover`` identified with a
*perturbed* physical prior (k_beta, Lock number, k_lat, k_lon off by 10-40 %).

What "truth" means here: the entries of the FULL 23-state ``linearize(params, trim)`` of the simulated
helicopter at the parameters' positions in the structure (``paper9(linear=lin)``: e.g. L_b = A[p, b_s],
B_lat = A[b_s, servo_lat] (the lateral servo is a known unit-DC-gain actuator in series), N_r = A[r, r] (bare
yaw damping), N_servo = A[r, servo_ped] (the tail servo is a hidden known-dynamics state inside the gyro
loop), N_col = A[r, servo_col]). These are *not* the residualized ``reduce("paper9")`` entries: reduce folds
the tail servo into equivalent yaw derivatives. Delays (tau_*) have no linearize() truth.
FRF truth = the full 23-state linearization (servos, gyro loop, translation, heave) times the command hold's
half-period delay, exp(-j w T/2) at the controller rate (200 Hz: 2.5 ms), which is what the simulator's
small-signal response equals (tests/model/test_simulator_vs_linearization.py); the identified delays tau_*
are that hold. The structure's own floor (its truth-parameter response, with the hold, vs the truth) is
printed beside the identified model's error.
Structure limit (part of the accuracy run): whether paper9 can meet (d) on every coherent point at any
parameters, and how far from the truth such parameters must be (``structure_limit``).
Speed: FRFs (5 windows, 4 inputs x 9 outputs, 20 min at 200 Hz) and the 9-state fit with CR statistics,
each against a straightforward scipy.signal.csd + scipy.optimize.least_squares baseline run here.
FRF estimator: the pipeline's default, the instrument (joint input-output) estimate with the excitation the
simulator logs (``exc_*``), with paper9's structure validity floors; the former H1 runs (paper9 also without
the validity floor) are printed as baselines from the same flights.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
import pandas as pd
from scipy import optimize, signal, stats

from heliid.ident.fit import fit_statespace, select_pairs
from heliid.ident.freq import identify_freq
from heliid.ident.frf import compute_frfs
from heliid.ident.stats import fit_statistics
from heliid.ident.structures import measured_outputs, paper9

INPUTS = ["delta_lat", "delta_lon", "delta_ped", "delta_col"]
OUTPUTS9 = ["phi", "theta", "psi", "p", "q", "r", "ax", "ay", "az"]


def simulator_flights():
    from heliid.model import HelicopterParams, linearize, trim
    from heliid.sim import simulate
    from heliid.sim import wind as W
    from heliid.sim.manoeuvres import tischler_sweep

    params = HelicopterParams.paper()
    man = tischler_sweep(axis="all", f_min_hz=0.08, f_max_hz=6.0, duration_s=110.0)
    flights = []
    for seed in (1, 2):
        try:
            wind = W.dryden(w20_m_s=1.5, height_m=5.0, duration_s=man.duration_s + 1.0, seed=seed)  # light
        except Exception as exc:  # noqa: BLE001 - report and fly in still air
            print(f"  (no Dryden wind: {exc}; still air)")
            wind = None
        res = simulate(params, man, wind=wind, seed=seed, dt=1e-3)
        if res.failed:
            raise RuntimeError(f"simulated flight failed: {res.failure}")
        flights.append(res.to_flight())
    tp = trim(params, height=5.0)
    lin = linearize(params, tp)
    return params, flights, lin


def _full_response(lin, outputs, w):
    """Response of the full linearization; ax, ay, az = the specific force (structures.measured_outputs)."""
    A, B = lin.A, lin.B
    C, D = measured_outputs(lin, outputs)
    X = np.linalg.solve(1j * w[:, None, None] * np.eye(A.shape[0])[None] - A[None],
                        np.broadcast_to(B, (len(w),) + B.shape).astype(complex))
    return C[None] @ X + D[None]


def accuracy_one(name, params, flights, lin, prior, prior_lin, reduce=True, label="", **kw):
    from heliid.ident.structures import get_structure

    truth_s = get_structure(name, linear=lin, params=params)
    truth = {q.name: q.value for q in truth_s.params}
    t0 = time.perf_counter()
    res = identify_freq(flights, name, params=prior, linear=prior_lin, truth=truth, reduce=reduce, **kw)
    st = res.model.extra["provenance"]["settings"]
    print(f"-- {name}{label}: identify_freq {time.perf_counter() - t0:.1f} s, J_ave = {res.fit.J_ave:.1f} "
          "(target <= 50)" + ("" if reduce else "  [no structure reduction: every default-free parameter is reported]"))
    print(f"  FRF estimator: {st['frf_estimator']} ({st['frf_estimator_reason']}); structure validity floors "
          + (", ".join(f"{k} {v:.2f}" for k, v in st["structure_valid_from_rad_s"].items()
                       if k.split("/")[0] in ("p", "q", "r")) or "none") + " rad/s")
    for k, v in res.fit.cost.items():
        print(f"    J {k:16s} {v:7.1f}")
    unseen = res.model.extra["provenance"]["settings"].get("fixed_unseen")
    if unseen:
        print(f"  kept at prior (no fitted pair responds): {', '.join(unseen)}")
    print("  parameter      value       truth    err %    CR %    I %   |err|/CR")
    n_in2, n_tot, n_cr10, n_cr10_ok, misses = 0, 0, 0, 0, []
    for row in res.model.parameters:
        if not row["free"] or row["name"].startswith("tau_"):
            continue
        v, tv, cr = row["value"], row["truth"], row["cr"]
        err = 100 * (v - tv) / abs(tv) if tv else float("inf")
        ratio = abs(v - tv) / cr if cr else np.inf
        n_tot += 1
        n_in2 += ratio <= 2
        if ratio > 2:
            misses.append(row["name"])
        if row["cr_percent"] < 10:
            n_cr10 += 1
            n_cr10_ok += abs(err) <= 5
        print(f"  {row['name']:9s} {v:11.4g} {tv:11.4g} {err:8.2f} {row['cr_percent']:7.2f} "
              f"{row['insensitivity_percent']:6.2f} {ratio:8.2f}")
    for row in res.model.parameters:
        if row["name"].startswith("tau_") and row["free"]:
            print(f"  {row['name']:9s} {row['value']:.4f} s (equivalent delay; no linearize() truth)")
    dropped = [(e["dropped"], e["reason"]) for e in res.log if e.get("dropped")]
    print("  reduction: " + "; ".join(f"{d} ({r})" for d, r in dropped))
    print(f"  CR < 10 % and within 5 % of truth: {n_cr10_ok}/{n_cr10} (target: all)")
    print(f"  truth within 2 CR: {n_in2}/{n_tot} = {100 * n_in2 / max(n_tot, 1):.0f} % (target >= 90 %)"
          + (f"; misses {', '.join(misses)}" if misses else ""))
    w = res.frf.freq_rad_s
    T_id = res.fit.response(w)
    # the simulator's small-signal response is linearize() times its command hold, exp(-j w T / 2) with T the
    # controller period (tests/model/test_simulator_vs_linearization.py): that product is the truth's FRF
    rate_hz = float(flights[0].meta["controller"]["rate_hz"])
    hold = np.exp(-0.5j * w / rate_hz)[:, None, None]
    T_true = _full_response(lin, res.frf.outputs, w) * hold
    rows = [truth_s.outputs.index(o) for o in res.frf.outputs]
    T_floor = truth_s.with_values({q.name: 0.0 for q in truth_s.params if q.delay_of}).frequency_response(
        w, outputs=rows) * hold
    print(f"  FRF match vs the full linearization times the {rate_hz:.0f} Hz command hold (half a period: "
          f"{500.0 / rate_hz:.1f} ms), where coherence >= 0.8 (identified | structure at truth);")
    print("  'all': every such point of the pair, 'fit range': those inside the pair's fit range [w_min, w_max]")
    worst = {"all": [0.0, 0.0], "fit range": [0.0, 0.0]}
    for p in res.fit.pairs:
        j, i = res.frf.index(p.output, p.input)
        coh = res.frf.coherence[:, j, i] >= 0.8
        for key, m in (("all", coh), ("fit range", coh & (w >= p.w_min * 0.999) & (w <= p.w_max * 1.001))):
            if not np.any(m):
                continue
            L = np.log(T_id[m, j, i] / T_true[m, j, i])
            Lf = np.log(T_floor[m, j, i] / T_true[m, j, i])
            ddb, ddeg = float(np.max(np.abs(L.real)) * 8.686), float(np.max(np.abs(np.degrees(L.imag))))
            worst[key] = [max(worst[key][0], ddb), max(worst[key][1], ddeg)]
            fdb, fdeg = np.max(np.abs(Lf.real)) * 8.686, np.max(np.abs(np.degrees(Lf.imag)))
            print(f"    {p.name:14s} {key:9s} max |dB| {ddb:5.2f}  max |deg| {ddeg:6.2f}   | floor {fdb:5.2f} dB "
                  f"{fdeg:6.2f} deg   ({m.sum()} points, {w[m][0]:.2f}-{w[m][-1]:.1f} rad/s)")
    for key, (wdb, wdeg) in worst.items():
        print(f"  worst ({key}): {wdb:.2f} dB, {wdeg:.2f} deg (target <= 1 dB, <= 5 deg)")
    print("  physical parameters (identified, 1 sigma) vs simulated helicopter:")
    phys_truth = {"k_beta_from_L_b": params.k_beta, "k_beta_from_M_a": params.k_beta,
                  "lock_number": params.lock_number, "k_lat": params.k_lat, "k_lon": params.k_lon,
                  "gyro_Ka": params.gyro_Ka, "gyro_kp_over_ki": params.gyro_kp / params.gyro_ki,
                  "tau_mr": 1.0 / truth["inv_tau"]}
    for k, v in res.physical.items():
        print(f"    {k:16s} {v['value']:10.4g} +- {v['sigma']:8.3g}   truth {phys_truth.get(k, float('nan')):10.4g}")
    return res


def accuracy():
    from heliid.model import linearize, trim

    print("== accuracy: simulator sweeps (stabilizer on, sensor noise, light turbulence)")
    t0 = time.perf_counter()
    params, flights, lin = simulator_flights()
    print(f"  simulated 2 flights in {time.perf_counter() - t0:.1f} s")
    prior = params.replace(k_beta=params.k_beta * 1.4, lock_number=params.lock_number * 1.25,
                           k_lat=params.k_lat * 0.85, k_lon=params.k_lon * 1.1)
    prior_lin = linearize(prior, trim(prior, height=5.0))
    # paper9 is the "9-state model"; hover (u, v, w, fitted on p, q, r, ax, ay, az) is the structure
    # that can reach the truth: reported reduced (the pipeline's output) and unreduced (every default-free one).
    # Defaults: the instrument FRF estimate (the flights log their excitation) and paper9's validity floors;
    # baselines in the same run: H1 (and for paper9 the sweep floor alone), as before.
    h1 = {"estimator": "H1"}
    out = {"paper9": accuracy_one("paper9", params, flights, lin, prior, prior_lin)}
    structure_limit(out["paper9"], params, lin, float(flights[0].meta["controller"]["rate_hz"]))
    out.update({
           "paper9 H1": accuracy_one("paper9", params, flights, lin, prior, prior_lin, label=" [baseline: H1, "
                                     "sweep floor only]", structure_floor=False, **h1)})
    out["hover"] = accuracy_one("hover", params, flights, lin, prior, prior_lin)
    out["hover H1"] = accuracy_one("hover", params, flights, lin, prior, prior_lin, label=" [baseline: H1]", **h1)
    out["hover (unreduced)"] = accuracy_one("hover", params, flights, lin, prior, prior_lin, reduce=False)
    out["hover (unreduced) H1"] = accuracy_one("hover", params, flights, lin, prior, prior_lin, reduce=False,
                                               label=" [baseline: H1]", **h1)
    return out


def scatter(n_rep: int, seed0: int = 101):
    """Bias and scatter against the CR bound of the pipeline itself: ``identify_freq`` exactly as in the
    accuracy run (perturbed prior, defaults, structure reduction) on n_rep independent flight pairs (new
    turbulence and noise seeds). Per parameter, over the flights where it stayed free: bias, std, mean CR,
    std/CR (~1: the bound has the right scale) and the share with the truth within 2 CR (the target (b)
    figure per parameter); a bias of many stds says the misses are systematic, not a wrong bound."""
    from heliid.ident.structures import get_structure
    from heliid.model import HelicopterParams, linearize, trim
    from heliid.sim import simulate
    from heliid.sim import wind as W
    from heliid.sim.manoeuvres import tischler_sweep

    params = HelicopterParams.paper()
    man = tischler_sweep(axis="all", f_min_hz=0.08, f_max_hz=6.0, duration_s=110.0)
    lin = linearize(params, trim(params, height=5.0))
    prior = params.replace(k_beta=params.k_beta * 1.4, lock_number=params.lock_number * 1.25,
                           k_lat=params.k_lat * 0.85, k_lon=params.k_lon * 1.1)
    prior_lin = linearize(prior, trim(prior, height=5.0))
    pairs = []
    for rep in range(n_rep):
        fl = []
        for seed in (seed0 + 2 * rep, seed0 + 1 + 2 * rep):
            wind = W.dryden(w20_m_s=1.5, height_m=5.0, duration_s=man.duration_s + 1.0, seed=seed)
            fl.append(simulate(params, man, wind=wind, seed=seed, dt=1e-3).to_flight())
        pairs.append(fl)
    for name in ("paper9", "hover"):
        truth = {q.name: q.value for q in get_structure(name, linear=lin, params=params).params}
        rows: dict[str, list[tuple[float, float]]] = {}
        Js, shares, pooled = [], [], [0, 0]
        for fl in pairs:
            res = identify_freq(fl, name, params=prior, linear=prior_lin)
            Js.append(res.fit.J_ave)
            n_in, n_all = 0, 0
            for r in res.model.parameters:
                if r["free"] and not r["name"].startswith("tau_"):
                    rows.setdefault(r["name"], []).append((r["value"], r["cr"]))
                    n_all += 1
                    n_in += abs(r["value"] - truth[r["name"]]) <= 2 * r["cr"]
            shares.append(100.0 * n_in / max(n_all, 1))
            pooled[0] += n_in
            pooled[1] += n_all
        print(f"-- scatter {name}: the pipeline on {n_rep} independent flight pairs, "
              f"J_ave {min(Js):.1f}-{max(Js):.1f}; target (b) share per flight pair: "
              + ", ".join(f"{x:.0f} %" for x in shares)
              + f" (mean {np.mean(shares):.0f} %)")
        k = round(pooled[1] / max(n_rep, 1))
        need = math.ceil(0.9 * k - 1e-9)
        p_run = stats.binom.sf(need - 1, k, 0.9545)  # unbiased estimates, exact Gaussian bounds
        print(f"  pooled over the {n_rep} pairs: the truth within 2 CR for {pooled[0]} of {pooled[1]} parameter "
              f"estimates ({100.0 * pooled[0] / max(pooled[1], 1):.1f} %; Gaussian 2-sigma coverage 95.4 %). With "
              f"{k} parameters a run reaches 90 % only with {need} of {k} inside, which unbiased estimates with "
              f"exact bounds do in {100 * p_run:.0f} % of runs")
        print("  parameter     truth      mean   bias %   std %  mean CR %  std/CR  bias/std  in 2 CR  free in")
        for n, vc in rows.items():
            v, c = np.array(vc).T
            t = truth[n]
            sd = v.std(ddof=1) if len(v) > 1 else float("nan")
            print(f"  {n:9s} {t:9.4g} {v.mean():9.4g} {100 * (v.mean() - t) / abs(t):8.2f} "
                  f"{100 * sd / abs(t):7.2f} {100 * c.mean() / abs(t):10.2f} {sd / c.mean():7.2f} "
                  f"{abs(v.mean() - t) / sd:9.1f} {np.mean(np.abs(v - t) <= 2 * c):8.2f}  {len(v)}/{n_rep}")


def structure_limit(res, params, lin, rate_hz: float):
    """Can paper9 meet target (d) on *every* coherent point (coherence >= 0.8 on these flights) at any
    parameters, and at what cost to targets (a), (b)? Two smooth epigraph problems (SLSQP) on the truth's
    exact response (full linearization times the command hold), over every default-free parameter of paper9
    including A_b and the delays, started at the truth:
    1. the smallest worst error, max over points of max(|dB|, |deg| / 5) (minimax, 1 = the target's edge);
    2. the smallest largest relative error of the reported rotor/control parameters compatible with
       (d) <= 1 dB and <= 5 deg on every such point (non-convex: the best of several starts, a local figure;
       Nelder-Mead on a finer grid, tried once, found 4.8 %).
    Printed, not asserted: this is the structure's limit, which no identification can pass."""
    from heliid.ident.structures import get_structure

    truth_s = get_structure("paper9", linear=lin, params=params)
    st = truth_s.with_values({q.name: 0.0 for q in truth_s.params if q.delay_of})
    truth = dict(zip(st.names, st.vector()))
    reported = [r["name"] for r in res.model.parameters if r["free"] and not r["name"].startswith("tau_")]
    w = res.frf.freq_rad_s
    hold = np.exp(-0.5j * w / rate_hz)[:, None, None]
    T_true = _full_response(lin, res.frf.outputs, w) * hold
    rows = [st.outputs.index(o) for o in res.frf.outputs]
    points = []  # (frf output row, input column, mask of coherent points)
    for p in res.fit.pairs:
        j, i = res.frf.index(p.output, p.input)
        points.append((j, i, res.frf.coherence[:, j, i] >= 0.8))

    def errors(theta):  # [dB ..., deg / 5 ...] on every coherent point of every fitted pair
        T = st.frequency_response(w, st.values_with(theta), outputs=rows)
        L = np.concatenate([np.log(T[m, j, i] / T_true[m, j, i]) for j, i, m in points])
        return np.concatenate([L.real * 8.686, np.degrees(L.imag) / 5.0])

    def rel(theta):
        v = dict(zip(st.names, st.values_with(theta)))
        return np.array([(v[n] - truth[n]) / abs(truth[n]) for n in reported])

    th0 = st.free_vector()
    e0 = errors(th0)
    n = len(th0)
    scale = np.where(th0 != 0, np.abs(th0), 1e-3)  # optimise theta / scale: parameters span 1e-3..1e3
    # 1. minimise t subject to t >= |e_k|
    cons = [{"type": "ineq", "fun": lambda z: z[-1] - errors(z[:n] * scale)},
            {"type": "ineq", "fun": lambda z: z[-1] + errors(z[:n] * scale)}]
    z0 = np.append(th0 / scale, np.abs(e0).max())
    sol1 = optimize.minimize(lambda z: z[-1], z0, constraints=cons, method="SLSQP",
                             options={"maxiter": 500, "ftol": 1e-10})
    th1 = sol1.x[:n] * scale
    # 2. minimise s subject to s >= |relative error| of every reported parameter and |e_k| <= 1
    cons2 = [{"type": "ineq", "fun": lambda z: 1.0 - errors(z[:n] * scale)},
             {"type": "ineq", "fun": lambda z: 1.0 + errors(z[:n] * scale)},
             {"type": "ineq", "fun": lambda z: z[-1] - rel(z[:n] * scale)},
             {"type": "ineq", "fun": lambda z: z[-1] + rel(z[:n] * scale)}]
    # non-convex: several starts (the minimax point, the truth, the truth perturbed), the best feasible one kept
    rng = np.random.default_rng(0)
    starts = [th1, th0] + [th0 * (1 + 0.03 * rng.standard_normal(n)) for _ in range(4)]
    sol2 = None
    for s0 in starts:
        z0 = np.append(s0 / scale, np.abs(rel(s0)).max())
        sol = optimize.minimize(lambda z: z[-1], z0, constraints=cons2, method="SLSQP",
                                options={"maxiter": 500, "ftol": 1e-12})
        feasible = np.abs(errors(sol.x[:n] * scale)).max() <= 1.0 + 1e-6
        if feasible and (sol2 is None or sol.x[-1] < sol2.x[-1]):
            sol2 = sol
    th2 = sol2.x[:n] * scale
    n_pts = sum(int(m.sum()) for _, _, m in points)
    print("== structure limit: paper9 against the truth's exact response on the accuracy run's "
          f"{n_pts} coherent points (coherence >= 0.8, {len(points)} fitted pairs), any parameters")
    print(f"  at the truth: worst {np.abs(e0).max():.2f} (max of |dB| and |deg| / 5; the target is 1)")
    print(f"  1. best worst error over every parameter: {np.abs(errors(th1)).max():.2f} ({sol1.message}); "
          "its parameters vs the truth:")
    r1 = rel(th1)
    print("     " + ", ".join(f"{nm} {100 * e:+.1f} %" for nm, e in zip(reported, r1)))
    e2 = np.abs(errors(th2)).max()
    r2 = rel(th2)
    print(f"  2. meeting (d) on every point (worst {e2:.3f}) needs a parameter {100 * np.abs(r2).max():.2f} % off "
          f"the truth (the best of {len(starts)} SLSQP starts; the problem is not convex):")
    print("     " + ", ".join(f"{nm} {100 * e:+.1f} %" for nm, e in zip(reported, r2)))
    crs = {r["name"]: r["cr"] for r in res.model.parameters if r["name"] in reported}
    off = {nm: abs(e) * abs(truth[nm]) / crs[nm] for nm, e in zip(reported, r2)}
    print(f"     in CR bounds of the accuracy run: largest {max(off.values()):.0f} CR ({max(off, key=off.get)}); "
          f"within 2 CR: {sum(v <= 2 for v in off.values())} of {len(off)}; within 5 % (target (a)): "
          f"{int(np.sum(np.abs(r2) <= 0.05))} of {len(r2)}")
    return sol1, sol2


def _speed_data(minutes=20.0, fs=200.0, seed=0):
    rng = np.random.default_rng(seed)
    n = int(minutes * 60 * fs)
    dt = 1 / fs
    t = np.arange(n) * dt
    u = signal.lfilter([1.0], [1, -0.95], rng.standard_normal((n, 4)), axis=0)
    ys = []
    for k in range(9):
        b, a = signal.butter(2, (1 + k) / (fs / 2))
        ys.append(signal.lfilter(b, a, u @ rng.standard_normal(4)) + 0.1 * rng.standard_normal(n))
    cols = {"time": t, **{nm: u[:, k] for k, nm in enumerate(INPUTS)}, **{nm: y for nm, y in zip(OUTPUTS9, ys)}}
    return pd.DataFrame(cols)


def speed():
    print("== speed (shared 2-core machine: timings pessimistic)")
    df = _speed_data()
    t0 = time.perf_counter()
    frf = compute_frfs(df, INPUTS, OUTPUTS9, w_max_rad_s=40.0, n_windows=5, n_freq=120)
    t_ours = time.perf_counter() - t0
    # baseline: scipy.signal.csd per pair and window length (FFT bins), solve Gxx^-1 Gxy per bin
    fs = 200.0
    x = df[INPUTS + OUTPUTS9].to_numpy()
    t0 = time.perf_counter()
    for T_w in frf.meta["windows_s"]:
        L = int(T_w * fs)
        kw = dict(fs=fs, window="hann", nperseg=L, noverlap=int(0.8 * L))
        G = {}
        for a in range(4):
            for b in range(13):
                G[a, b] = signal.csd(x[:, a], x[:, b], **kw)[1]
        nf = len(G[0, 0])
        Gxx = np.array([[G[a, b] if b < 4 else None for b in range(4)] for a in range(4)]).transpose(2, 0, 1)
        Gxy = np.array([[G[a, 4 + j] for j in range(9)] for a in range(4)]).transpose(2, 0, 1)
        np.linalg.solve(Gxx.astype(complex), Gxy)
        assert nf > 0
    t_base = time.perf_counter() - t0
    print(f"  FRFs 5 windows x 4 inputs x 9 outputs, 20 min at 200 Hz: {t_ours:.2f} s (target < 2 s); "
          f"scipy.signal.csd baseline {t_base:.2f} s; ratio {t_base / t_ours:.1f}x")

    # fit speed: paper9 on an exact FRF of a perturbed model (all 16 default-free parameters)
    truth = paper9()
    w = np.geomspace(0.3, 40, 120)
    rows = [truth.outputs.index(o) for o in ("p", "q", "r")]
    T = truth.frequency_response(w, outputs=rows)
    from heliid.ident.frf import FRF

    rng = np.random.default_rng(3)
    noisy = T * np.exp(0.02 * (rng.standard_normal(T.shape) + 1j * rng.standard_normal(T.shape)))
    frf9 = FRF(w, noisy, np.full(T.shape, 0.95), np.full(T.shape, 0.02), truth.inputs, ["p", "q", "r"])
    start = truth.with_values({n: v * 1.2 for n, v in zip(truth.free_names, truth.free_vector())})
    pairs = select_pairs(frf9, None)
    t0 = time.perf_counter()
    fit = fit_statespace(frf9, start, pairs)
    fit_statistics(fit)
    t_fit = time.perf_counter() - t0
    # baseline: the same cost, model FRFs by a python loop over frequencies, scipy default options
    names = start.free_names
    t0 = time.perf_counter()

    def resid(th):
        vals = start.values_with(th)
        M, F, G, H0, _ = start.matrices(vals)
        tau = start.delays(vals)
        act = start.actuator_response(w)
        out = []
        for p in pairs:
            j, i = frf9.index(p.output, p.input)
            r = start.outputs.index(p.output)
            for k in np.flatnonzero(p.mask):
                Tm = (H0 @ np.linalg.solve(1j * w[k] * M - F, G))[r, i] * np.exp(-1j * w[k] * tau[i]) * act[k, i]
                e = np.log(frf9.response[k, j, i] / Tm)
                out += [8.686 * e.real, 0.1321 * np.degrees(e.imag)]
        return np.array(out)

    sol = optimize.least_squares(resid, start.free_vector(), max_nfev=200)
    Jb = sol.jac
    np.linalg.pinv(Jb.T @ Jb)
    t_fit_base = time.perf_counter() - t0
    print(f"  paper9 fit ({len(names)} free, {len(pairs)} pairs) + CR statistics: {t_fit:.2f} s (target < 20 s); "
          f"loop-over-frequency scipy baseline {t_fit_base:.2f} s (nfev {sol.nfev}); ratio {t_fit_base / t_fit:.1f}x")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="frequency-domain identification benchmark (issue 4)")
    ap.add_argument("--scatter", type=int, default=0, metavar="N",
                    help="also identify N independent flight pairs: bias and scatter vs the CR bound")
    ap.add_argument("--scatter-seed", type=int, default=101, metavar="S",
                    help="first seed of the scatter flights (pairs S, S+1; S+2, S+3; ...)")
    ap.add_argument("--only", choices=["speed", "accuracy", "scatter"], default=None,
                    help="run one part only (scatter needs --scatter N)")
    args = ap.parse_args()
    print("command: python benchmarks/bench_ident_freq.py" + (f" --scatter {args.scatter}" if args.scatter else "")
          + (f" --scatter-seed {args.scatter_seed}" if args.scatter_seed != 101 else "")
          + (f" --only {args.only}" if args.only else ""), flush=True)
    if args.only in (None, "speed"):
        speed()
    if args.only in (None, "accuracy"):
        try:
            accuracy()
        except Exception as exc:  # noqa: BLE001
            print(f"accuracy benchmark on the simulator failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            raise
    if args.scatter and args.only in (None, "scatter"):
        scatter(args.scatter, args.scatter_seed)
