"""Verification flights: the test a flight-test engineer flies to check an identified model.

Practice (Tischler & Remple, PRACTICE.md): verify on inputs not used for the identification, in every axis,
with the model driven by all measured controls at once, and judge it over all outputs. The flight here is
a doublet in each axis in sequence, each followed by a rest in which the stabilizer brings the helicopter
back, at amplitudes sized per axis for a clear response that stays in the linear range of hover.
"""

from __future__ import annotations

import math

import numpy as np

from heliid.errors import ParameterError
from heliid.sim.manoeuvres import AXES, EXCITATION_RATE_HZ, SWEEP_HEIGHT_M, Manoeuvre, hover_reference

__all__ = ["VERIFICATION_AMPLITUDE", "doublet_sequence"]

#: doublet amplitudes at the actuator (rad of servo input) for the paper's helicopter in hover, sized per axis
#: for a comparable response (about 4-5 deg of roll and pitch attitude, 20-30 deg/s of roll, pitch and yaw rate
#: in the stabilized hover; the pitch axis has the larger inertia and gets the larger input), 8-14 % of the
#: servo travel
VERIFICATION_AMPLITUDE = {"lat": 0.02, "lon": 0.03, "ped": 0.05, "col": 0.004}


def doublet_sequence(axes=("lat", "lon", "ped"), amplitudes: dict | None = None, pulse_s: float = 0.5,
                     rest_s: float = 3.0, lead_s: float = 2.0, height_m: float = SWEEP_HEIGHT_M) -> Manoeuvre:
    """A doublet (+A for pulse_s, -A for pulse_s) in each axis in turn, ``rest_s`` of hover after each,
    ``lead_s`` of hover before the first; amplitudes (rad) default to :data:`VERIFICATION_AMPLITUDE`.
    Segments name each doublet (kind "manoeuvre", name "doublet", its axis, start and end)."""
    axes = [axes] if isinstance(axes, str) else list(axes)
    bad = [a for a in axes if a not in AXES]
    if bad or not axes:
        raise ParameterError(f"unknown axis {', '.join(map(repr, bad)) or '(none)'}; expected some of "
                             f"{', '.join(AXES)}", where="axes")
    for name, v in (("pulse_s", pulse_s), ("rest_s", rest_s), ("lead_s", lead_s)):
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(f"{name} must be positive, got {v}", where=name)
    amp = dict(VERIFICATION_AMPLITUDE)
    amp.update(amplitudes or {})
    width = 2.0 * pulse_s
    duration = lead_s + len(axes) * (width + rest_s)
    t = np.arange(int(round(duration * EXCITATION_RATE_HZ)) + 1) / EXCITATION_RATE_HZ
    exc = np.zeros((t.size, 4))
    segs = []
    t0 = lead_s
    for a in axes:
        col = AXES.index(a)
        exc[(t >= t0) & (t < t0 + pulse_s), col] = amp[a]
        exc[(t >= t0 + pulse_s) & (t < t0 + width), col] = -amp[a]
        segs.append({"kind": "manoeuvre", "name": "doublet", "axis": a, "t_start": t0, "t_end": t0 + width,
                     "signal": "doublet", "pulse_s": pulse_s, "amplitude": float(amp[a])})
        t0 += width + rest_s
    ref, ref_dt = hover_reference(duration, (0.0, 0.0, -height_m))
    params = {"axes": axes, "amplitudes": {a: float(amp[a]) for a in axes}, "pulse_s": pulse_s, "rest_s": rest_s,
              "lead_s": lead_s, "height_m": height_m, "duration_s": duration}
    return Manoeuvre("doublet_sequence", "verification: a doublet in each axis in sequence", float(duration),
                     np.ascontiguousarray(exc), 1.0 / EXCITATION_RATE_HZ, ref, ref_dt, segs, "hover", params)
