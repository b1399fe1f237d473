"""Nonlinear Monte Carlo flights: perturbed helicopters x wind/noise seeds, for each controller.

A case is a JSON-able dict: controller name and spec (CONTROLLER.json path or "stabilizer"), scenario name
and options, the parameter-sample index and its seed, and the flight seed (wind turbulence and sensor
noise). :func:`fly_cases` (top level, picklable) flies a list of cases with one ``simulate_batch`` call,
so the same code runs serially, in a process pool or on Dask workers (:mod:`heliid.validate.campaign`).

Parameter perturbations (``PERTURBATION``, relative 1-sigma, Gaussian, clipped at 3 sigma) cover the
uncertain parameters of ERRATA's table (mass, inertias, lift slope, profile drag, hub stiffness, hub
height, drag areas, ground-effect scale). Sample 0 is the nominal helicopter.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from heliid.validate.flight import command_offsets, load_flyable, main_hover_phase, outer_slopes, reference_table

__all__ = ["PERTURBATION", "perturb_params", "make_cases", "fly_cases", "summarize_campaign"]

PERTURBATION: dict[str, float] = {
    "mass": 0.03, "Jx": 0.10, "Jy": 0.10, "Jz": 0.10, "a_mr": 0.05, "cd0_mr": 0.20, "k_beta": 0.20,
    "l_hg": 0.08, "S_fx": 0.30, "S_fy": 0.30, "S_fz": 0.30, "ge_scale": 0.20,
}
SUMMARY_METRICS = ("pos_h_rms_cm", "pos_h_max_cm", "pos_v_rms_cm", "phi_err_rms_deg", "theta_err_rms_deg",
                   "psi_err_rms_deg", "phi_err_peak_deg", "theta_err_peak_deg", "saturation_s",
                   "bounds_true_max_abs_e")  # the last: the true state's funnel peak (state-feedback controllers)

_CACHE: dict[str, Any] = {}


def perturb_params(params, sample: int, seed: int, spread: dict[str, float] | None = None):
    """HelicopterParams with the listed fields scaled by (1 + sd z), z ~ N(0, 1) clipped to +-3; sample 0 nominal."""
    if sample == 0:
        return params
    spread = PERTURBATION if spread is None else spread
    rng = np.random.default_rng([int(seed), int(sample)])
    ch = {}
    for k, sd in spread.items():
        v = getattr(params, k, None)
        if v is None or v == 0:
            continue
        ch[k] = float(v) * (1.0 + sd * float(np.clip(rng.standard_normal(), -3, 3)))
    return params.replace(**ch)


def make_cases(controllers: dict[str, str], scenario: str, n_flights: int, seed: int = 0,
               duration_s: float | None = None, n_seeds: int = 1, options: dict | None = None) -> list[dict]:
    """n_flights cases per controller: ceil(n_flights / n_seeds) parameter samples x n_seeds wind seeds.

    The same (sample, seed) pairs are flown by every controller.
    """
    n_samples = -(-n_flights // n_seeds)
    pairs = [(s, seed + 1 + s * n_seeds + k) for s in range(n_samples) for k in range(n_seeds)][:n_flights]
    return [{"controller": name, "controller_spec": str(spec), "scenario": scenario, "duration_s": duration_s,
             "options": dict(options or {}), "sample": s, "param_seed": int(seed), "seed": int(fs)}
            for name, spec in controllers.items() for s, fs in pairs]


def _controller(spec: str, params):
    key = spec
    if key not in _CACHE:
        _CACHE[key] = load_flyable(spec, params)
    return _CACHE[key]


def fly_cases(cases: list[dict]) -> list[dict]:
    """Fly cases (one simulate_batch call); per case: failed, failure time/cause and main-hover metrics."""
    from heliid.model import HelicopterParams
    from heliid.sim import actuator_limits, simulate_batch
    from heliid.validate.metrics import phase_metrics
    from heliid.validate.scenarios import build_scenario

    nominal = HelicopterParams.paper()
    batch, meta = [], []
    for c in cases:
        sc = build_scenario(c["scenario"], c.get("duration_s"), c["seed"], **c.get("options", {}))
        p = perturb_params(nominal, c["sample"], c["param_seed"])
        ctrl = _controller(c["controller_spec"], nominal)  # designed on the nominal helicopter
        batch.append({"params": p, "manoeuvre": sc.manoeuvre, "wind": sc.wind, "controller": ctrl,
                      "duration_s": sc.duration_s, "seed": int(c["seed"])})
        meta.append((sc, p, ctrl))
    out = []
    for res, (sc, p, ctrl), c in zip(simulate_batch(batch), meta, cases):
        u_min, u_max = actuator_limits(p)
        ph = phase_metrics(res.tables["truth"], res.tables["actuators"], reference_table(sc),
                           res.tables.get("controller"), list(sc.manoeuvre.segments), sc.duration_s, res.failure,
                           u_min, u_max, p.skid_height, command_offsets=command_offsets(c["controller_spec"]),
                           outer_m=outer_slopes(ctrl))
        main = main_hover_phase(ph) or {}
        row = {"failed": res.failed, "failure_time_s": None if not res.failed else float(res.failure["time"]),
               "failure_cause": None if not res.failed else str(res.failure["cause"]), "phase": main.get("phase")}
        for m in SUMMARY_METRICS:
            v = main.get(m)
            row[m] = float(v) if v is not None else np.nan
        land = next((q for q in ph if q.get("kind") == "landing"), None)
        if land is not None:
            v = land.get("touchdown_speed_m_s")
            row["touchdown_speed_m_s"] = np.nan if v is None else float(v)
        out.append(row)
    return out


def summarize_campaign(df: pd.DataFrame) -> dict[str, dict[str, Any]]:
    """Per controller: n, failed, and median / p95 / max of each metric over the completed flights."""
    out: dict[str, dict[str, Any]] = {}
    for name, g in df.groupby("controller", sort=False):
        d: dict[str, Any] = {"n": int(len(g)), "failed": int(g["failed"].sum())}
        ok = g[~g["failed"].astype(bool)]
        for m in (*SUMMARY_METRICS, "touchdown_speed_m_s"):
            if m in ok:
                v = ok[m].to_numpy(dtype=float)
                v = v[np.isfinite(v)]
                if v.size:
                    d[m] = {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "max": float(v.max())}
        out[str(name)] = d
    return out
