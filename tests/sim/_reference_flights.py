"""Short reference flights whose outputs are stored (tests/sim/data/reference_flights.npz) to prove that speed
work leaves the simulator's outputs unchanged (test_reference_flights.py).

The stored file was generated with ``python tests/sim/_reference_flights.py`` at commit bff8c41, before the
batch-speed changes of issue 2; regenerate it only for a deliberate change of the model or the loop.
The flights were flown by the then default controller, the baseline stabilizer on raw GPS: since the default
flies the navigation filter (2026-12-12), the cases give that controller explicitly (:func:`raw_gps_stabilizer`).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "data" / "reference_flights.npz"
TABLES = ("imu", "attitude", "gps", "velocity", "actuators", "truth", "controller", "wind")


def raw_gps_stabilizer(params, manoeuvre, wind=None):
    """The stabilizer simulate() built by default when the file was stored: designed at the manoeuvre's hover
    point (its highest reference point, the first wind sample) as ``heliid.sim.simulate._prepare`` does, on
    raw GPS."""
    from heliid.model import trim
    from heliid.sim import BaselineStabilizer

    ref = manoeuvre.reference
    height = float(-ref[int(np.argmin(ref[:, 2])), 2])
    wind0 = wind.values[0] if wind is not None else np.zeros(3)
    return BaselineStabilizer(params, trim(params, height=height, psi=0.0, wind_ned=tuple(wind0)),
                              navigation_filter=False)


def cases():
    """(name, single-flight kwargs) of the reference flights; the batch case flies all of them in one call."""
    out = []
    for name, kw in _cases():
        out.append((name, {**kw, "controller": raw_gps_stabilizer(kw["params"], kw["manoeuvre"], kw.get("wind"))}))
    return out


def _cases():
    from heliid.model import HelicopterParams
    from heliid.sim import manoeuvres, wind

    p = HelicopterParams.paper()
    return [
        ("sweep_dryden", dict(params=p, manoeuvre=manoeuvres.build_manoeuvre("tischler_sweep"), duration_s=3.0,
                              seed=1, wind=wind.dryden(w20_m_s=5.0, height_m=5.0, duration_s=3.0, seed=1))),
        ("multisine_heavy", dict(params=p.replace(mass=p.mass * 1.04), manoeuvre=manoeuvres.multisine(
            duration_s=3.0, period_s=1.0, lead_s=0.5, tail_s=0.5), seed=7,
            wind=wind.dryden(w20_m_s=7.7, height_m=5.0, duration_s=3.0, seed=3))),
        ("gust_anemometer", dict(params=p, manoeuvre=manoeuvres.hover(duration_s=3.0), seed=3,
                                 wind=wind.gust_test(kind="sweep", duration_s=3.0, t_start_s=0.2, f_min_hz=0.5,
                                                     f_max_hz=2.0))),
        ("takeoff", dict(params=p, manoeuvre=manoeuvres.paper_profile(), duration_s=4.0, seed=4)),
        ("hover_still", dict(params=p, manoeuvre=manoeuvres.hover(duration_s=1.5), seed=5)),
    ]


def tables_of(result) -> dict[str, np.ndarray]:
    out = {}
    for t in TABLES:
        df = result.tables.get(t)
        if df is not None:
            out[t] = df.to_numpy(dtype=np.float64)
            out[t + "__cols"] = np.array(list(df.columns))
    return out


def compute(batch: bool = True) -> dict[str, np.ndarray]:
    """Every table of every reference flight: name/single|batch|cold/table (and table__cols, the column names)."""
    from heliid.sim import simulate, simulate_batch

    cs = cases()
    arrays = {}
    for name, kw in cs:
        for k, v in tables_of(simulate(**kw)).items():
            arrays[f"{name}/single/{k}"] = v
    if batch:
        for (name, _), r in zip(cs, simulate_batch([kw for _, kw in cs])):
            for k, v in tables_of(r).items():
                arrays[f"{name}/batch/{k}"] = v
    # the plain (cold) right-hand side path of the loop, as any other plant would run
    from heliid.sim import engine

    saved = engine.warm_variant
    engine.warm_variant = lambda s: None
    try:
        name, kw = cs[0]
        for k, v in tables_of(simulate(**kw)).items():
            arrays[f"{name}/cold/{k}"] = v
    finally:
        engine.warm_variant = saved
    return arrays


if __name__ == "__main__":
    arrays = compute(batch=False)  # the batch must equal the single flights: stored once
    if "--check" not in sys.argv:
        DATA.parent.mkdir(exist_ok=True)
        np.savez_compressed(DATA, **arrays)
        print(f"wrote {DATA} ({DATA.stat().st_size / 1024:.0f} KiB, {len(arrays)} arrays)")
