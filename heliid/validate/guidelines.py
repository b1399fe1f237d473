"""Guideline values the closed-loop metrics are checked against, with their sources (one home).

The values are the usual flight-control defaults; pass ``overrides`` (name -> limit) to the analysis
functions to use a programme's own numbers. Sources are quoted in ``docs/validation.md``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

__all__ = ["GUIDELINES", "Guideline", "Check", "check"]


@dataclass(frozen=True)
class Guideline:
    name: str
    limit: float
    sense: str  # ">=" or "<="
    unit: str
    source: str


GUIDELINES: dict[str, Guideline] = {g.name: g for g in [
    Guideline("closed_loop_stable", 1.0, ">=", "", "a stable closed loop (all poles in the open left half plane)"),
    Guideline("min_damping", 0.35, ">=", "", "ADS-33E-PRF / MIL-F-9490D: damping of closed-loop modes >= 0.35"),
    Guideline("gain_margin_db", 6.0, ">=", "dB", "MIL-F-9490D / SAE AS94900: loop-at-a-time GM >= 6 dB"),
    Guideline("phase_margin_deg", 45.0, ">=", "deg", "MIL-F-9490D / SAE AS94900: loop-at-a-time PM >= 45 deg"),
    Guideline("disk_gain_margin_db", 6.0, ">=", "dB",
              "multiloop disk margin equivalent to +-6 dB (alpha >= 2/3, disk PM >= 36.9 deg)"),
    Guideline("sensitivity_peak_db", 6.0, "<=", "dB", "peak |S| <= 6 dB (Ms <= 2), usual robustness rule"),
    Guideline("disturbance_rejection_peak_db", 5.0, "<=", "dB", "DRP <= 5 dB (Berger et al., ADS-33-class DRB/DRP)"),
    Guideline("disturbance_rejection_bandwidth", 1.0, ">=", "rad/s", "DRB >= ~1 rad/s (ADS-33-class, full scale)"),
    Guideline("attitude_bandwidth", 2.0, ">=", "rad/s", "ADS-33E-PRF attitude bandwidth, Level 1 order (full scale)"),
    Guideline("phase_delay_s", 0.2, "<=", "s", "ADS-33E-PRF phase delay tau_p <= ~0.2 s (Level 1 order)"),
    Guideline("flight_completed", 1.0, ">=", "", "no crash, divergence or NaN (simulator failure checks)"),
    Guideline("touchdown_speed_m_s", 0.5, "<=", "m/s", "gentle skid landing (heliid default; the simulator "
              "counts > 2 m/s as a crash)"),
    Guideline("prescribed_bounds_held", 1.0, ">=", "", "eqs. 26-29: the outer loop's |e_i| < 1 throughout"),
    Guideline("prescribed_bounds_held_true_state", 1.0, ">=", "", "eqs. 26-29 on the simulator's true state: "
              "|e_i| < 1 throughout, as the paper's bounds promise (the controller sees only its estimate)"),
    Guideline("hinf_design_channel", math.nan, "<=", "", "eq. 21 on this model: ||T_wz|| not above the design gamma"),
    Guideline("hinf_wind_to_attitude_rates", math.nan, "<=", "", "reported (no default limit; give one in overrides)"),
]}


@dataclass
class Check:
    """One metric against one guideline: value, limit, pass/fail (None when the metric is undefined)."""

    name: str
    where: str
    value: float | None
    limit: float | None
    sense: str
    unit: str
    passed: bool | None
    source: str

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def check(name: str, value: Any, where: str = "", overrides: dict[str, float] | None = None,
          limit: float | None = None) -> Check:
    """Compare value with the guideline called name (limit from overrides or the argument if given)."""
    g = GUIDELINES[name]
    lim = limit if limit is not None else (overrides or {}).get(name, g.limit)
    v = None if value is None else float(value)
    if v is None or math.isnan(v) or lim is None or math.isnan(lim):
        passed = None
    elif g.sense == ">=":
        passed = bool(v >= lim)
    else:
        passed = bool(v <= lim)
    return Check(name, where, v, None if lim is None or math.isnan(lim) else float(lim), g.sense, g.unit, passed,
                 g.source)
