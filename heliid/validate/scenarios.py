"""Named, parameterized validation scenarios, built from heliid.sim's public manoeuvres and wind fields.

- ``paper``: the paper's experiment (Sec. IV): take-off from the 0.20 m platform (standing on its skids,
  CG at skid height; docs/architecture.md), climb to CG height 0.65 m, turn the heading to 273.5 deg,
  hover (20 min by default), land; the fan blowing 3 m/s toward ``wind_toward_deg`` from the end of the
  climb to the start of the landing (1-cos spin-up/down, 15 % band-limited turbulence); ground effect is
  part of the model; sensor noise on (the paper's accuracies).
- ``dryden_hover``: hover at 0.65 m in MIL-F-8785C Dryden turbulence (light, W20 = 7.7 m/s).
- ``attitude_steps``: attitude step commands through the controller interface, whose reference carries
  position, velocity, acceleration and heading: acceleration-reference pulses (+a, -a, consistent
  position/velocity) give roll and then pitch step commands of atan(a/g) via the outer loop's
  feed-forward, then heading steps of +-30 deg.
- ``one_minus_cos_gust``: hover at 0.65 m and a discrete 1-cos gust of 3 m/s over 2 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from heliid.errors import ParameterError

__all__ = ["Scenario", "SCENARIOS", "build_scenario", "paper_scenario", "dryden_hover", "attitude_steps",
           "one_minus_cos_gust", "PAPER_HOVER_S"]

PAPER_HOVER_S = 1200.0  # the paper's "about 20 minutes"
HOVER_HEIGHT_M = 0.65


@dataclass
class Scenario:
    """A manoeuvre, a wind field and sensor settings, with its name and options (for the report)."""

    name: str
    description: str
    manoeuvre: Any  # heliid.sim.Manoeuvre
    wind: Any | None  # heliid.sim.WindField
    duration_s: float
    options: dict[str, Any] = field(default_factory=dict)
    wind_toward_deg: float | None = None
    sensors: Any | None = None  # heliid.sim.SensorConfig (None = defaults, noise on)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "description": self.description, "duration_s": self.duration_s,
                "options": self.options, "wind": None if self.wind is None else self.wind.to_dict(),
                "wind_toward_deg": self.wind_toward_deg, "manoeuvre": self.manoeuvre.to_dict()}


def paper_scenario(duration_s: float | None = None, seed: int = 0, wind_speed_m_s: float = 3.0,
                   wind_toward_deg: float = 90.0, turbulence: float = 0.15, heading_deg: float = 273.5,
                   hover_height_m: float = HOVER_HEIGHT_M) -> Scenario:
    """The paper's take-off / climb / turn / 20-minute hover / landing in the fan gust.

    duration_s : whole flight (s); default the fixed phases plus a 1200-s hover. Shorter values shorten
    the hover only. seed : the turbulence seed of the fan.
    """
    from heliid.sim import manoeuvres, wind

    fixed_s = 100.0 - _hold(manoeuvres.paper_profile(duration_s=100.0))  # the profile's fixed phases
    d = float(fixed_s + PAPER_HOVER_S if duration_s is None else duration_s)
    if d <= fixed_s:
        raise ParameterError(f"duration {d:g} s leaves no hover: the paper profile's fixed phases take "
                             f"{fixed_s:g} s", where="--duration")
    man = manoeuvres.paper_profile(duration_s=d, hover_height_m=hover_height_m, heading_deg=heading_deg)
    phases = [s for s in man.segments if s.get("kind") == "phase"]
    t_on = next(s["t_end"] for s in phases if s["name"] == "takeoff")
    t_land = next(s["t_start"] for s in phases if s["name"] == "landing")
    ramp = 3.0
    w = wind.fan_gust(peak_m_s=wind_speed_m_s, toward_deg=wind_toward_deg, t_on_s=t_on, ramp_s=ramp,
                      hold_s=max(0.0, t_land - t_on - 2 * ramp), turbulence=turbulence, duration_s=d, seed=seed)
    return Scenario("paper", f"paper Sec. IV: take-off from the platform, climb to {hover_height_m:g} m, turn to "
                    f"{heading_deg:g} deg, hover {d - fixed_s:g} s, land; fan {wind_speed_m_s:g} m/s toward "
                    f"{wind_toward_deg:g} deg; ground effect; sensor noise", man, w, d,
                    {"duration_s": d, "seed": seed, "wind_speed_m_s": wind_speed_m_s,
                     "wind_toward_deg": wind_toward_deg, "turbulence": turbulence, "heading_deg": heading_deg,
                     "hover_height_m": hover_height_m}, wind_toward_deg)


def _hold(man) -> float:
    ph = [s for s in man.segments if s.get("kind") == "phase" and s["name"] == "hover"]
    return max(s["t_end"] - s["t_start"] for s in ph) if ph else 0.0


def dryden_hover(duration_s: float | None = None, seed: int = 0, w20_m_s: float = 7.7,
                 height_m: float = HOVER_HEIGHT_M) -> Scenario:
    """Hover in Dryden turbulence (default 120 s, light turbulence)."""
    from heliid.sim import manoeuvres, wind

    d = float(120.0 if duration_s is None else duration_s)
    man = manoeuvres.hover(duration_s=d, height_m=height_m)
    w = wind.dryden(w20_m_s=w20_m_s, height_m=height_m, duration_s=d, seed=seed)
    return Scenario("dryden_hover", f"hover at {height_m:g} m in Dryden turbulence, W20 = {w20_m_s:g} m/s", man, w,
                    d, {"duration_s": d, "seed": seed, "w20_m_s": w20_m_s, "height_m": height_m}, None)


def _pulse_axis(t, t0, T, a):
    """Acceleration +a on [t0, t0+T), -a on [t0+T, t0+2T): consistent velocity and position."""
    acc = np.where((t >= t0) & (t < t0 + T), a, 0.0) - np.where((t >= t0 + T) & (t < t0 + 2 * T), a, 0.0)
    tau = np.clip(t - t0, 0, 2 * T)
    vel = np.where(tau <= T, a * tau, a * (2 * T - tau))
    pos = np.where(tau <= T, 0.5 * a * tau**2, a * T**2 - 0.5 * a * (2 * T - tau) ** 2)
    return pos, vel, acc


def attitude_steps(duration_s: float | None = None, seed: int = 0, step_deg: float = 5.0, hold_s: float = 2.0,
                   heading_step_deg: float = 30.0, height_m: float = 5.0) -> Scenario:
    """Roll, pitch and heading step commands (outer-loop feed-forward of acceleration pulses; heading steps)."""
    from heliid.sim import manoeuvres

    d = float(40.0 if duration_s is None else duration_s)
    if d < 36.0:
        raise ParameterError(f"attitude_steps needs at least 36 s, got {d:g} s", where="--duration")
    man = manoeuvres.hover(duration_s=d, height_m=height_m)
    ref = man.reference.copy()
    t = np.arange(ref.shape[0]) * man.reference_dt
    a = 9.81 * math.tan(math.radians(step_deg))
    pe, ve, ae = _pulse_axis(t, 3.0, hold_s, a)  # roll right then left
    pn, vn, an = _pulse_axis(t, 13.0, hold_s, -a)  # nose up (decelerate north) then down
    ref[:, 1] += pe
    ref[:, 4] += ve
    ref[:, 7] += ae
    ref[:, 0] += pn
    ref[:, 3] += vn
    ref[:, 6] += an
    h = math.radians(heading_step_deg)
    ref[:, 9] = np.where((t >= 23.0) & (t < 29.0), h, 0.0) + np.where((t >= 29.0) & (t < 35.0), -h, 0.0)
    segs = [{"kind": "manoeuvre", "name": "attitude_steps", "t_start": 0.0, "t_end": d},
            {"kind": "phase", "name": "roll_steps", "t_start": 3.0, "t_end": 13.0},
            {"kind": "phase", "name": "pitch_steps", "t_start": 13.0, "t_end": 23.0},
            {"kind": "phase", "name": "heading_steps", "t_start": 23.0, "t_end": min(d, 36.0)}]
    from heliid.sim import Manoeuvre

    man2 = Manoeuvre("attitude_steps", f"roll/pitch steps of {step_deg:g} deg, heading steps of "
                     f"{heading_step_deg:g} deg", d, man.excitation, man.excitation_dt, ref, man.reference_dt, segs,
                     man.start, {"step_deg": step_deg, "hold_s": hold_s, "heading_step_deg": heading_step_deg,
                                 "height_m": height_m, "duration_s": d})
    return Scenario("attitude_steps", man2.description + f" at {height_m:g} m", man2, None, d,
                    {"duration_s": d, "seed": seed, "step_deg": step_deg, "hold_s": hold_s,
                     "heading_step_deg": heading_step_deg, "height_m": height_m}, None)


def one_minus_cos_gust(duration_s: float | None = None, seed: int = 0, amplitude_m_s: float = 3.0,
                       length_s: float = 2.0, toward_deg: float = 90.0, height_m: float = HOVER_HEIGHT_M) -> Scenario:
    """Hover and one discrete 1-cos gust starting at t = 5 s."""
    from heliid.sim import manoeuvres, wind

    d = float(20.0 if duration_s is None else duration_s)
    man = manoeuvres.hover(duration_s=d, height_m=height_m)
    w = wind.one_minus_cos(amplitude_m_s=amplitude_m_s, t_start_s=5.0, length_s=length_s, toward_deg=toward_deg)
    man.segments = list(man.segments) + [
        {"kind": "phase", "name": "before_gust", "t_start": 0.0, "t_end": 5.0},
        {"kind": "phase", "name": "gust", "t_start": 5.0, "t_end": 5.0 + length_s},
        {"kind": "phase", "name": "recovery", "t_start": 5.0 + length_s, "t_end": d}]
    return Scenario("one_minus_cos_gust", f"hover at {height_m:g} m, 1-cos gust {amplitude_m_s:g} m/s over "
                    f"{length_s:g} s toward {toward_deg:g} deg", man, w, d,
                    {"duration_s": d, "seed": seed, "amplitude_m_s": amplitude_m_s, "length_s": length_s,
                     "toward_deg": toward_deg, "height_m": height_m}, toward_deg)


#: name -> builder(duration_s=None, seed=0, **options)
SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "paper": paper_scenario,
    "dryden_hover": dryden_hover,
    "attitude_steps": attitude_steps,
    "one_minus_cos_gust": one_minus_cos_gust,
}


def build_scenario(name: str, duration_s: float | None = None, seed: int = 0, **options: Any) -> Scenario:
    """A registered scenario by name; unknown names and options are one-line errors."""
    if name not in SCENARIOS:
        raise ParameterError(f"unknown scenario {name!r}; choose from {', '.join(SCENARIOS)}", where="--scenario")
    import inspect

    accepted = set(inspect.signature(SCENARIOS[name]).parameters)
    extra = set(options) - accepted
    if extra:
        raise ParameterError(f"scenario {name!r} does not take {', '.join(sorted(extra))}", where="--scenario")
    if duration_s is not None and not (duration_s > 0 and math.isfinite(duration_s)):
        raise ParameterError(f"duration must be a positive number of seconds, got {duration_s}", where="--duration")
    return SCENARIOS[name](duration_s=duration_s, seed=seed, **options)
