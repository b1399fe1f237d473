"""`simulate` and `simulate_batch`: the paper model flown through a manoeuvre, with wind, sensors and a controller.

Both build :class:`heliid.sim.engine.FlightSetup` objects from :class:`heliid.model.HelicopterParams`
and run them through the compiled loop; a batch runs flights in parallel (numba ``prange``) and keeps
only the logged channels at their logging rates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from heliid import __version__
from heliid.errors import ParameterError, TrimError
from heliid.sim.engine import FailureLimits, FlightSetup, run_setups
from heliid.sim.manoeuvres import Manoeuvre, build_manoeuvre
from heliid.sim.result import SimResult, build_tables
from heliid.sim.sensors import SensorConfig
from heliid.sim.wind import WindField


@dataclass
class _Context:
    setup: FlightSetup
    meta: dict
    segments: list
    log_channels: list


def actuator_limits(params) -> tuple[np.ndarray, np.ndarray]:
    """Command limits (rad) = the servo position limits of the parameter set."""
    lo = np.array([params.servo_lat_min, params.servo_lon_min, params.servo_ped_min, params.servo_col_min])
    hi = np.array([params.servo_lat_max, params.servo_lon_max, params.servo_ped_max, params.servo_col_max])
    return lo, hi


def _ground_state(params, ref0: np.ndarray, trim_point) -> np.ndarray:
    """At rest on the skids at the reference's first point, level; rotor, gyro and servos as at hover trim."""
    x = np.zeros(23)
    x[0], x[1] = ref0[0], ref0[1]
    x[2] = -params.skid_height
    x[8] = ref0[9]
    x[12:23] = trim_point.x[12:23]
    return x


def _prepare(params=None, manoeuvre: Manoeuvre | str = "hover", wind: WindField | None = None, controller=None,
             duration_s: float | None = None, seed: int = 0, dt: float = 1e-3,
             sensors: SensorConfig | None = None, initial=None, limits: FailureLimits | None = None) -> _Context:
    from heliid.model import HelicopterParams, TrimPoint, rhs, trim

    params = HelicopterParams.paper() if params is None else params
    if not isinstance(params, HelicopterParams):
        raise ParameterError(f"params must be a HelicopterParams, got {type(params).__name__}", where="simulate")
    man = build_manoeuvre(manoeuvre) if isinstance(manoeuvre, str) else manoeuvre
    duration = float(man.duration_s if duration_s is None else duration_s)
    sensors = SensorConfig() if sensors is None else sensors
    limits = FailureLimits() if limits is None else limits
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, got {seed!r}", where="simulate")
    ref0 = man.reference[0]
    wind0 = wind.values[0] if wind is not None else np.zeros(3)
    # the design hover point: the highest point of the reference (the hover of a take-off profile);
    # a trim is needed only for the default stabilizer and the default initial state
    i_hover = int(np.argmin(man.reference[:, 2]))
    hover_height = float(-man.reference[i_hover, 2])
    need_trim = controller is None or initial is None
    try:
        trim_point = trim(params, height=hover_height, psi=0.0, wind_ned=tuple(wind0))
    except TrimError:
        if need_trim:
            raise
        trim_point = None  # e.g. an unflyable test helicopter given its own controller and initial state
    if initial is None:
        if man.start == "ground":
            x0 = _ground_state(params, ref0, trim_point)
        else:
            tp0 = trim(params, height=float(-ref0[2]), psi=float(ref0[9]), wind_ned=tuple(wind0))
            x0 = tp0.x.copy()
            x0[0], x0[1] = ref0[0], ref0[1]
    elif isinstance(initial, TrimPoint):
        x0 = initial.x.copy()
    else:
        x0 = np.asarray(initial, dtype=float).copy()
    if controller is None:
        from heliid.sim.stabilizer import BaselineStabilizer

        controller = BaselineStabilizer(params, trim_point)
    u_min, u_max = actuator_limits(params)
    setup = FlightSetup(
        rhs=rhs, pvec=params.to_vector(), x0=x0, g=params.g, skid_height=params.skid_height,
        controller=controller, controller_state=controller.initial_state(trim_point),
        controller_params=controller.params_vector(), duration_s=duration, dt=dt,
        excitation=man.excitation, excitation_dt=man.excitation_dt, reference=man.reference,
        reference_dt=man.reference_dt,
        wind=wind.values if wind is not None else np.zeros((1, 3)), wind_dt=wind.dt if wind is not None else 1.0,
        anemometer=bool(wind is not None and wind.anemometer), sensors=sensors, seed=int(seed),
        u_min=u_min, u_max=u_max, limits=limits,
    )
    describe = getattr(controller, "describe", None)
    meta = {
        "source": {"name": "heliid.sim", "kind": "simulation"}, "format": "heliid.sim",
        "heliid_version": __version__, "vehicle": "paper helicopter (simulated)",
        "tables_rate_hz": {"imu": sensors.imu_hz, "attitude": sensors.attitude_hz, "gps": sensors.gps_hz,
                           "velocity": sensors.gps_hz, "actuators": controller.rate_hz,
                           "wind": sensors.anemometer_hz, "truth": sensors.truth_hz,
                           "controller": min(sensors.controller_log_hz, controller.rate_hz)},
        "params": params.to_dict(), "seed": int(seed), "dt": dt, "duration_s": duration,
        "manoeuvre": man.to_dict(), "wind": wind.to_dict() if wind is not None else None,
        "controller": describe() if describe else {"name": controller.name, "rate_hz": controller.rate_hz},
        "sensors": sensors.to_dict(), "limits": limits.to_dict(), "u_min": u_min.tolist(), "u_max": u_max.tolist(),
        "integrator": "RK4, fixed step", "trim": trim_point.to_dict() if trim_point is not None else None,
    }
    if not setup.anemometer:
        meta["tables_rate_hz"].pop("wind")
    segs = [dict(s) for s in man.segments] + ([dict(s) for s in wind.segments] if wind is not None else [])
    segs = [{**s, "t_end": min(s["t_end"], duration)} for s in segs if s["t_start"] < duration]
    return _Context(setup, meta, segs, list(controller.log_channels))


def _finish(raw, ctx: _Context) -> SimResult:
    from heliid.model import STATE_NAMES

    tables = build_tables(raw, list(STATE_NAMES), ctx.log_channels, ctx.setup.excitation, ctx.setup.excitation_dt)
    segs = ctx.segments
    if raw.failure is not None:
        tf = raw.failure["time"]
        segs = [{**s, "t_end": min(s["t_end"], tf)} for s in segs if s["t_start"] < tf]
    failure = None if raw.failure is None else {"time": raw.failure["time"], "cause": raw.failure["cause"]}
    return SimResult(tables, ctx.meta, segs, failure)


def simulate(params=None, manoeuvre: Manoeuvre | str = "hover", wind: WindField | None = None, controller=None,
             duration_s: float | None = None, seed: int = 0, dt: float = 1e-3, sensors: SensorConfig | None = None,
             initial=None, progress: Callable[[float], None] | None = None,
             limits: FailureLimits | None = None) -> SimResult:
    """Fly one simulated flight (fixed-step RK4 at 1/dt Hz, all in compiled code).

    params : HelicopterParams (default: the paper's). manoeuvre : a Manoeuvre or a registered name.
    wind : a WindField (None = still air). controller : a Controller (None = BaselineStabilizer designed
    at the manoeuvre's hover point, flying its navigation filter). duration_s : default the manoeuvre's.
    seed : noise seed (the same seed gives the same flight bit for bit). initial : None (trim at the
    reference's start, or resting on the skids for a ground start), a TrimPoint, or a 23-state array. A
    failure (NaN, divergence, attitude limit, hard ground impact) ends the flight and is reported in
    ``SimResult.failure``.
    The controller's ``initial_state`` receives the hover trim at the manoeuvre's hover point (None only
    when no trim exists and both ``controller`` and ``initial`` were given).
    """
    ctx = _prepare(params, manoeuvre, wind, controller, duration_s, seed, dt, sensors, initial, limits)
    raw = run_setups([ctx.setup], progress=progress)[0]
    return _finish(raw, ctx)


def simulate_batch(cases: list[dict[str, Any]], progress: Callable[[float], None] | None = None) -> list[SimResult]:
    """Many flights in one call: each case is a dict of :func:`simulate`'s keyword arguments.

    Flights that share a controller type run in parallel in the compiled loop (numba prange, all cores).
    Results are in the order of ``cases`` and equal, bit for bit, what :func:`simulate` gives per case.
    """
    if not cases:
        return []
    ctxs = []
    for i, c in enumerate(cases):
        if not isinstance(c, dict):
            raise ParameterError(f"case {i} is a {type(c).__name__}, expected a dict of simulate() arguments",
                                 where="simulate_batch")
        unknown = set(c) - {"params", "manoeuvre", "wind", "controller", "duration_s", "seed", "dt", "sensors",
                            "initial", "limits"}
        if unknown:
            raise ParameterError(f"case {i}: unknown keys {', '.join(sorted(unknown))}", where="simulate_batch")
        ctxs.append(_prepare(**c))
    raws = run_setups([c.setup for c in ctxs], progress=progress)
    return [_finish(r, c) for r, c in zip(raws, ctxs)]


