"""Speed of heliid.validate: the full paper scenario for three controllers, 1000-sample linear robustness,
100 nonlinear Monte Carlo flights of 60 s.

Targets (issue 7): paper scenario (20-minute hover) x 3 controllers < 10 s; 1000-sample robustness < 10 s;
100 x 60-s Monte Carlo flights < 60 s locally. Baselines measured in the same run: one paper flight alone
(simulate, the serial cost per controller), per-sample python-control objects (ss + stability_margins +
norm) for the robustness campaign, and single simulate() calls for the Monte Carlo.

Controllers: CONTROLLER.json files from heliid.control when that stage can synthesize them, otherwise
three differently weighted heliid.sim BaselineStabilizers (printed). The linear campaigns use the
physical paper9 model (heliid.model linearize -> reduce) with a synthetic 5 % covariance on its nonzero
A/B entries (the physical model has none) and an LQR design on it.
Run: python benchmarks/bench_validate.py
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg


def paper9_with_covariance(rel_sd: float = 0.05):
    from heliid.model import HelicopterParams, linearize, trim

    p = HelicopterParams.paper()
    m = linearize(p, trim(p, height=0.65)).reduce("paper9").to_model()
    params, pmap = [], []
    for mat in ("A", "B"):
        M = getattr(m, mat)
        for r, c in zip(*np.nonzero(np.abs(M) > 1e-6)):
            if m.states[r] in ("phi", "theta", "psi"):
                continue  # kinematics are exact
            name = f"{mat}_{m.states[r]}_{r}_{c}"
            params.append({"name": name, "value": float(M[r, c]), "free": True})
            pmap.append({"parameter": name, "matrix": mat, "row": int(r), "col": int(c), "scale": 1.0})
    sd = np.array([rel_sd * abs(q["value"]) for q in params])
    m.parameters, m.parameter_map = params, pmap
    m.covariance = {"names": [q["name"] for q in params], "matrix": np.diag(sd**2).tolist()}
    return m


def lqr_on(m):
    from heliid.validate import LinearController

    B = m.B[:, :3]
    q = {"phi": 50.0, "theta": 50.0, "psi": 20.0, "p": 1.0, "q": 1.0, "r": 1.0}
    Q = np.diag([q.get(s, 1e-3) for s in m.states])
    P = scipy.linalg.solve_continuous_are(m.A, B, Q, np.eye(3))
    F = -B.T @ P
    return LinearController(F=F, states=list(m.states), inputs=list(m.inputs[:3]), kind="lqr", name="lqr")


def three_controllers():
    """H-infinity + PPC, LQR and PID controllers from heliid.control on the physical paper9 model."""
    import tempfile
    from pathlib import Path

    try:
        from heliid.control import synthesize
    except ImportError:
        try:
            from heliid.control.design import synthesize
        except ImportError:
            synthesize = None
    from heliid.model import HelicopterParams, linearize, trim

    p = HelicopterParams.paper()
    tp = trim(p, height=0.65)
    if synthesize is None:
        from heliid.sim import BaselineStabilizer

        print("controllers: three BaselineStabilizers (heliid.control cannot synthesize here)")
        return {f"stabilizer_x{s}": BaselineStabilizer(p, tp, input_size=(0.03 * s, 0.03 * s, 0.1 * s, 0.01 * s))
                for s in (1, 2, 4)}
    from heliid.validate.flight import load_flyable

    model = linearize(p, tp).reduce("paper9").to_model()
    folder = Path(tempfile.mkdtemp(prefix="bench_validate_"))
    out = {}
    for kind in ("hinf_ppc", "lqr", "pid"):
        path = folder / f"{kind}.json"
        synthesize(model, kind=kind).save(path)
        out[kind] = load_flyable(path)
    print(f"controllers: heliid.control hinf_ppc, lqr, pid designed on the physical paper9 model ({folder})")
    return out


def bench_paper(ctrls) -> None:
    from heliid.model import HelicopterParams
    from heliid.sim import simulate
    from heliid.validate import fly_scenario
    from heliid.validate.scenarios import build_scenario

    sc = build_scenario("paper")  # 1231 s: the fixed phases + 20 minutes of hover
    fly_scenario(build_scenario("paper", duration_s=40.0), ctrls)  # compile/warm caches
    one = next(iter(ctrls.values()))
    t0 = time.perf_counter()
    simulate(HelicopterParams.paper(), sc.manoeuvre, sc.wind, one, sc.duration_s, seed=0)
    t_one = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = fly_scenario(sc, ctrls, seed=0)
    t_all = time.perf_counter() - t0
    fails = {n: (o.failure or {}).get("cause") for n, o in out.items()}
    print(f"paper scenario {sc.duration_s:.0f} s x {len(ctrls)} controllers (flights + metrics): {t_all:.2f} s "
          f"(target < 10 s) | one flight alone {t_one:.2f} s -> x{len(ctrls) * t_one / t_all:.2f} vs serial; "
          f"failures {fails}")


def bench_robustness() -> None:
    import control

    from heliid.validate import robustness

    m = paper9_with_covariance()
    c = lqr_on(m)
    robustness(m, c, n=20, seed=0)  # warm
    t0 = time.perf_counter()
    r = robustness(m, c, n=1000, seed=0)
    t_vec = time.perf_counter() - t0
    # baseline: python-control objects per sample (actuator loop-at-a-time margins + wind norm), 20 samples
    samples = m.sample(20, np.random.default_rng(0))
    B3 = slice(0, 3)
    t0 = time.perf_counter()
    for s in samples:
        A, B = s.A, s.B[:, B3]
        for i in range(3):
            o = [j for j in range(3) if j != i]
            control.stability_margins(control.ss(A + B[:, o] @ c.F[o], B[:, [i]], -c.F[[i]], 0))
        control.norm(control.ss(A + B @ c.F, s.E, np.eye(9)[[0, 1, 8, 2, 3, 6]], 0), "inf", method="slycot")
    t_pc = (time.perf_counter() - t0) / 20 * 1000
    print(f"robustness 1000 samples (9 states, 3 actuator + 9 sensor loops, disk, H-inf): {t_vec:.2f} s "
          f"(target < 10 s) | python-control per sample (actuator loops + norm only) ~{t_pc:.1f} s for 1000 "
          f"-> x{t_pc / t_vec:.1f}; share stable {r.share_stable:.3f}")


def bench_monte_carlo() -> None:
    from heliid.model import HelicopterParams, trim
    from heliid.sim import BaselineStabilizer, simulate
    from heliid.validate import run_campaign
    from heliid.validate.montecarlo import fly_cases, make_cases
    from heliid.validate.scenarios import build_scenario

    cases = make_cases({"stabilizer": "stabilizer"}, "paper", 100, seed=0, duration_s=60.0)
    run_campaign(cases[:2], fly_cases, batched=True)  # warm
    t0 = time.perf_counter()
    df = run_campaign(cases, fly_cases, batched=True, chunk_size=50)
    t_mc = time.perf_counter() - t0
    p = HelicopterParams.paper()
    ctrl = BaselineStabilizer(p, trim(p, height=0.65))
    sc = build_scenario("paper", duration_s=60.0, seed=1)
    t0 = time.perf_counter()
    for k in range(3):
        simulate(p, sc.manoeuvre, sc.wind, ctrl, 60.0, seed=k)
    t_one = (time.perf_counter() - t0) / 3
    print(f"Monte Carlo 100 flights x 60 s (serial back-end, simulate_batch chunks): {t_mc:.2f} s (target < 60 s) | "
          f"single simulate() x 100 ~{100 * t_one:.1f} s -> x{100 * t_one / t_mc:.2f}; "
          f"failed {int(df['failed'].sum())}")


def main() -> None:
    bench_paper(three_controllers())
    bench_robustness()
    bench_monte_carlo()


if __name__ == "__main__":
    main()
