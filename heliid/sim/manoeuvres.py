"""Flight-test manoeuvres: excitation added at the actuators, a reference trajectory, and segments.

Every builder returns a :class:`Manoeuvre`. The excitation (rad, columns ``delta_lat, delta_lon,
delta_ped, delta_col``) is added to the controller's output before the actuator limits; the reference
(:data:`heliid.sim.controller.REF_CHANNELS`, absolute NED) is what the stabilizer holds or tracks.
Signals and their sources (see docs/simulator.md):

- Tischler exponential sweep (PRACTICE.md): two cycles at w_min, then
  w(t) = w_min + K (w_max - w_min), K = 0.0187 (exp(4 t / T) - 1), then back to trim.
- ArduPilot chirp (``AP_Math/chirp.cpp``, LOG-FORMATS.md 2.4): 1 s delay, dwell of 2 / f_start at
  f_start, w(t) = w_min exp(ln(w_max/w_min) (t - t_c)/(T - t_c)), raised-cosine fade in/out.
- SIDPAC-style orthogonal multisines: harmonics of 1/T interleaved across the axes, Schroeder phases,
  then clipping iterations that lower the relative peak factor (max - min) / (2 sqrt(2) rms).
- Doublet and 3-2-1-1 steps; a plain hover; the paper's take-off / hover / yaw turn / landing profile
  (Sec. IV) as a smooth (minimum-jerk) reference trajectory.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from heliid.errors import ParameterError

AXES = ("lat", "lon", "ped", "col")
#: default excitation amplitudes at the actuator (rad of servo input), small enough for hover sweeps
DEFAULT_AMPLITUDE = {"lat": 0.02, "lon": 0.02, "ped": 0.05, "col": 0.004}
#: default hover height for identification manoeuvres (CG above ground, m): out of ground effect
SWEEP_HEIGHT_M = 5.0
#: the paper's hover height (CG above ground, m; architecture.md conventions)
PAPER_HOVER_HEIGHT_M = 0.65
EXCITATION_RATE_HZ = 200.0
REFERENCE_RATE_HZ = 100.0


@dataclass
class Manoeuvre:
    """Excitation (n, 4) on a grid of ``excitation_dt``, reference (m, 10) on ``reference_dt``, segments.

    ``start`` is "hover" (the flight starts trimmed at the reference's first point) or "ground" (at rest
    on the skids at that point). ``params`` are the builder's arguments (for the flight's metadata).
    """

    name: str
    description: str
    duration_s: float
    excitation: np.ndarray
    excitation_dt: float
    reference: np.ndarray
    reference_dt: float
    segments: list[dict] = field(default_factory=list)
    start: str = "hover"
    params: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)  # derived figures (e.g. multisine peak factors)

    def to_dict(self) -> dict:
        """JSON-able description (no arrays)."""
        return {"name": self.name, "description": self.description, "duration_s": self.duration_s,
                "start": self.start, "params": self.params, "info": self.info}

    def excitation_at(self, t) -> np.ndarray:
        """Excitation interpolated at times t (s), zero outside the grid (as the simulator applies it)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        grid = np.arange(self.excitation.shape[0]) * self.excitation_dt
        out = np.column_stack([np.interp(t, grid, self.excitation[:, j], left=0.0, right=0.0) for j in range(4)])
        return out


# ----------------------------------------------------------------------------------------- helpers
def _axes(axis) -> list[str]:
    if axis in (None, "all"):
        return list(AXES)
    names = [axis] if isinstance(axis, str) else list(axis)
    for a in names:
        if a not in AXES:
            raise ParameterError(f"unknown axis {a!r}; expected one of {', '.join(AXES)} or all", where="axis")
    return names


def _amp(axis: str, amplitude) -> float:
    a = DEFAULT_AMPLITUDE[axis] if amplitude is None else float(amplitude)
    if not (math.isfinite(a) and a >= 0):
        raise ParameterError(f"amplitude must be a non-negative number of rad, got {amplitude}", where="amplitude")
    return a


def _positive(name: str, value: float) -> float:
    if value is None or not (math.isfinite(value) and value > 0):
        raise ParameterError(f"{name} must be positive, got {value}", where=name)
    return float(value)


def _freqs(f_min_hz, f_max_hz) -> tuple[float, float]:
    f0 = _positive("f_min_hz", f_min_hz)
    f1 = _positive("f_max_hz", f_max_hz)
    if f1 <= f0:
        raise ParameterError(f"f_max_hz ({f1}) must be above f_min_hz ({f0})", where="f_max_hz")
    if f1 > EXCITATION_RATE_HZ / 4:
        raise ParameterError(f"f_max_hz {f1} is above {EXCITATION_RATE_HZ / 4} Hz (excitation grid)", where="f_max_hz")
    return f0, f1


def _grid(duration_s: float, rate_hz: float = EXCITATION_RATE_HZ) -> np.ndarray:
    return np.arange(int(round(duration_s * rate_hz)) + 1) / rate_hz


def hover_reference(duration_s: float, pos_ned=(0.0, 0.0, -SWEEP_HEIGHT_M), psi_rad: float = 0.0):
    """A constant reference (two identical rows spanning the flight)."""
    row = np.zeros(10)
    row[0:3] = pos_ned
    row[9] = psi_rad
    return np.vstack([row, row]), max(float(duration_s), 1e-3)


def _build(name, description, duration, exc, segments, params, height_m, info=None) -> Manoeuvre:
    ref, ref_dt = hover_reference(duration, (0.0, 0.0, -height_m))
    return Manoeuvre(name, description, float(duration), np.ascontiguousarray(exc), 1.0 / EXCITATION_RATE_HZ,
                     ref, ref_dt, segments, "hover", params, info or {})


def _column(axis: str) -> int:
    return AXES.index(axis)


# ----------------------------------------------------------------------------------------- signals
def tischler_signal(t, amplitude: float, f_min_hz: float, f_max_hz: float, t_sweep_s: float):
    """Tischler's exponential sweep after two cycles at w_min: (signal, instantaneous frequency Hz).

    t is measured from the start of the dwell; the sweep proper starts at t_d = 2 / f_min and lasts
    t_sweep_s: w = w_min + K (w_max - w_min), K = 0.0187 (exp(4 tau / T) - 1), tau = t - t_d.
    """
    t = np.asarray(t, dtype=float)
    w0, w1 = 2 * math.pi * f_min_hz, 2 * math.pi * f_max_hz
    td = 2.0 / f_min_hz
    tau = np.clip(t - td, 0.0, t_sweep_s)
    C2 = 0.0187
    # phase = integral of w: w0 tau + (w1 - w0) C2 (T/4 (exp(4 tau/T) - 1) - tau)
    phase_sweep = w0 * tau + (w1 - w0) * C2 * (t_sweep_s / 4 * np.expm1(4 * tau / t_sweep_s) - tau)
    phase = np.where(t < td, w0 * np.clip(t, 0, None), w0 * td + phase_sweep)
    freq = np.where(t < td, f_min_hz, (w0 + C2 * np.expm1(4 * tau / t_sweep_s) * (w1 - w0)) / (2 * math.pi))
    sig = amplitude * np.sin(phase)
    sig = np.where((t < 0) | (t > td + t_sweep_s), 0.0, sig)
    return sig, freq


def ardupilot_chirp_signal(t, amplitude, f_start_hz, f_stop_hz, t_rec_s, t_fade_in_s, t_fade_out_s, t_const_s):
    """ArduPilot's ``Chirp::update`` (AP_Math/chirp.cpp) vectorized: (signal, instantaneous frequency Hz)."""
    t = np.asarray(t, dtype=float)
    wmin, wmax = 2 * math.pi * f_start_hz, 2 * math.pi * f_stop_hz
    B = math.log(wmax / wmin)
    win = np.ones_like(t)
    if t_fade_in_s > 0:
        win = np.where(t <= t_fade_in_s, 0.5 - 0.5 * np.cos(math.pi * t / t_fade_in_s), win)
    if t_fade_out_s > 0:
        fo = (t > t_rec_s - t_fade_out_s) & (t <= t_rec_s)
        win = np.where(fo, 0.5 - 0.5 * np.cos(math.pi * (t - (t_rec_s - t_fade_out_s)) / t_fade_out_s + math.pi), win)
    e = np.exp(B * (t - t_const_s) / (t_rec_s - t_const_s))
    sweep = np.sin((wmin * (t_rec_s - t_const_s) / B) * (e - 1))
    dwell = np.sin(wmin * t - wmin * t_const_s)
    sig = np.where(t <= t_const_s, dwell, sweep) * win * amplitude
    freq = np.where(t <= t_const_s, wmin, wmin * e) / (2 * math.pi)
    sig = np.where((t <= 0) | (t > t_rec_s), 0.0, sig)
    return sig, np.where(t > t_rec_s, f_stop_hz, freq)


def relative_peak_factor(x) -> float:
    """SIDPAC relative peak factor (max - min) / (2 sqrt(2) rms): 1 for a single sine."""
    x = np.asarray(x, dtype=float)
    rms = math.sqrt(float(np.mean(x * x)))
    return float((x.max() - x.min()) / (2 * math.sqrt(2) * rms)) if rms > 0 else math.nan


def multisine_signals(n_axes: int, period_s: float, f_min_hz: float, f_max_hz: float, rate_hz: float,
                      iterations: int = 40):
    """Orthogonal multisines over one period: (signals (n, n_axes), harmonics per axis, peak factors).

    Harmonics k / T, f_min <= k/T <= f_max, dealt to the axes in turn (interleaved), equal amplitude;
    Schroeder phases phi_k = -pi k (k - 1) / N per axis; then iterations of clip-and-reproject that
    keep only each axis's own harmonics (so orthogonality is exact) and retain the lowest peak factor.
    Each signal is scaled to a peak |x| of 1.
    """
    n = int(round(period_s * rate_hz))
    k_lo = max(int(math.ceil(f_min_hz * period_s - 1e-9)), 2)  # SIDPAC: f_min >= 2/T
    k_hi = int(math.floor(f_max_hz * period_s + 1e-9))
    ks = np.arange(k_lo, k_hi + 1)
    if ks.size < n_axes:
        raise ParameterError(
            f"only {ks.size} harmonics of 1/{period_s:g} s between {f_min_hz} and {f_max_hz} Hz for {n_axes} axes",
            where="multisine",
        )
    t = np.arange(n) / rate_hz
    sigs, harmonics, pfs = [], [], []
    for j in range(n_axes):
        kj = ks[j::n_axes]
        N = kj.size
        phases = -math.pi * np.arange(1, N + 1) * np.arange(0, N) / N  # Schroeder
        arg = 2 * math.pi * np.outer(t, kj / period_s)
        x = np.cos(arg + phases).sum(axis=1)
        best, best_pf = x, relative_peak_factor(x)
        for _ in range(iterations):
            clip = 0.85 * np.max(np.abs(x))
            X = np.fft.rfft(np.clip(x, -clip, clip))
            phases = np.angle(X[kj])
            x = np.cos(arg + phases).sum(axis=1)
            pf = relative_peak_factor(x)
            if pf < best_pf:
                best, best_pf = x, pf
        sigs.append(best / np.max(np.abs(best)))
        harmonics.append(kj)
        pfs.append(best_pf)
    return np.column_stack(sigs), harmonics, pfs


# ----------------------------------------------------------------------------------------- builders
def hover(duration_s: float = 60.0, height_m: float = SWEEP_HEIGHT_M) -> Manoeuvre:
    """Hold a hover point (no excitation)."""
    d = _positive("duration_s", duration_s)
    exc = np.zeros((2, 4))
    seg = [{"kind": "manoeuvre", "name": "hover", "t_start": 0.0, "t_end": d}]
    return _build("hover", "hover at a fixed point", d, exc, seg, {"duration_s": d, "height_m": height_m}, height_m)


def _sequence(axes, per_axis_s, make, rest_s):
    """Concatenate one excitation block per axis, separated by rest periods; returns (exc, blocks)."""
    n_total = sum(per_axis_s) + rest_s * (len(axes) + 1)
    t = _grid(n_total)
    exc = np.zeros((t.size, 4))
    t0 = rest_s
    blocks = []
    for a, dur in zip(axes, per_axis_s):
        sig, extra = make(a, t - t0)
        exc[:, _column(a)] += sig
        blocks.append((a, t0, t0 + dur, extra))
        t0 += dur + rest_s
    return exc, blocks, n_total


def tischler_sweep(axis="lat", amplitude=None, f_min_hz: float = 0.2, f_max_hz: float = 10.0,
                   duration_s: float = 90.0, lead_s: float = 3.0, tail_s: float = 5.0,
                   height_m: float = SWEEP_HEIGHT_M) -> Manoeuvre:
    """Tischler exponential sweep per axis: trim, two cycles at f_min, sweep to f_max, back to trim.

    duration_s is per axis (lead + dwell + sweep + tail); ``axis="all"`` flies the axes one after another.
    """
    f0, f1 = _freqs(f_min_hz, f_max_hz)
    d = _positive("duration_s", duration_s)
    t_sweep = d - lead_s - tail_s - 2.0 / f0
    if t_sweep <= 2.0 / f0:
        raise ParameterError(
            f"duration {d:g} s leaves {t_sweep:.3g} s of sweep after the lead, tail and two cycles at {f0:g} Hz",
            where="duration_s",
        )
    axes = _axes(axis)
    active = 2.0 / f0 + t_sweep

    def make(a, tt):
        return tischler_signal(tt, _amp(a, amplitude), f0, f1, t_sweep)[0], {}

    exc, blocks, total = _sequence(axes, [active] * len(axes), make, lead_s)
    total += tail_s - lead_s
    segs = [{"kind": "sweep", "axis": a, "f_min_hz": f0, "f_max_hz": f1, "t_start": s, "t_end": e,
             "signal": "tischler", "amplitude": _amp(a, amplitude)} for a, s, e, _ in blocks]
    segs.insert(0, {"kind": "manoeuvre", "name": "tischler_sweep", "t_start": 0.0, "t_end": total})
    params = {"axis": axis, "amplitude": amplitude, "f_min_hz": f0, "f_max_hz": f1, "duration_s": d,
              "lead_s": lead_s, "tail_s": tail_s, "height_m": height_m}
    return _build("tischler_sweep", "Tischler exponential frequency sweep at the actuator", total, exc, segs,
                  params, height_m, {"t_sweep_s": t_sweep})


def ardupilot_chirp(axis="lat", amplitude=None, f_min_hz: float = 0.5, f_max_hz: float = 10.0,
                    duration_s: float = 70.0, fade_in_s: float | None = None, fade_out_s: float = 2.0,
                    delay_s: float = 1.0, tail_s: float = 3.0, height_m: float = SWEEP_HEIGHT_M) -> Manoeuvre:
    """ArduPilot SystemID chirp per axis (SID_T_REC = duration_s, dwell 2 / f_start, raised-cosine fades).

    fade_in_s defaults to min(15 s, duration / 5) (ArduPilot's default is SID_T_FADE_IN = 15 s).
    """
    f0, f1 = _freqs(f_min_hz, f_max_hz)
    t_rec = _positive("duration_s", duration_s)
    t_const = 2.0 / f0
    fi = min(15.0, t_rec / 5) if fade_in_s is None else float(fade_in_s)
    if t_rec <= t_const + fade_out_s:
        raise ParameterError(f"duration {t_rec:g} s is shorter than the dwell 2/f_min = {t_const:g} s plus fade-out",
                             where="duration_s")
    axes = _axes(axis)

    def make(a, tt):
        return ardupilot_chirp_signal(tt, _amp(a, amplitude), f0, f1, t_rec, fi, fade_out_s, t_const)[0], {}

    exc, blocks, total = _sequence(axes, [t_rec] * len(axes), make, delay_s)
    total += tail_s - delay_s
    segs = [{"kind": "sweep", "axis": a, "f_min_hz": f0, "f_max_hz": f1, "t_start": s, "t_end": e,
             "signal": "ardupilot_chirp", "amplitude": _amp(a, amplitude)} for a, s, e, _ in blocks]
    segs.insert(0, {"kind": "manoeuvre", "name": "ardupilot_chirp", "t_start": 0.0, "t_end": total})
    params = {"axis": axis, "amplitude": amplitude, "f_min_hz": f0, "f_max_hz": f1, "duration_s": t_rec,
              "fade_in_s": fi, "fade_out_s": fade_out_s, "delay_s": delay_s, "tail_s": tail_s, "height_m": height_m}
    return _build("ardupilot_chirp", "ArduPilot SystemID-style chirp with Hann fades", total, exc, segs, params,
                  height_m, {"t_const_s": t_const})


def multisine(axis="all", amplitude=None, f_min_hz: float = 0.1, f_max_hz: float = 5.0, duration_s: float = 60.0,
              period_s: float = 20.0, lead_s: float = 2.0, tail_s: float = 3.0,
              height_m: float = SWEEP_HEIGHT_M) -> Manoeuvre:
    """Orthogonal multisines on several axes at once (SIDPAC style), repeated over whole periods.

    f_min_hz is raised to 2 / period_s if lower. Each axis peaks at its amplitude.
    """
    T = _positive("period_s", period_s)
    f0, f1 = _freqs(max(f_min_hz, 2.0 / T), f_max_hz)
    d = _positive("duration_s", duration_s)
    n_per = int((d - lead_s - tail_s) // T)
    if n_per < 1:
        raise ParameterError(f"duration {d:g} s holds no full period of {T:g} s after lead and tail",
                             where="duration_s")
    axes = _axes(axis)
    sig, harmonics, pfs = multisine_signals(len(axes), T, f0, f1, EXCITATION_RATE_HZ)
    t = _grid(d)
    exc = np.zeros((t.size, 4))
    i0 = int(round(lead_s * EXCITATION_RATE_HZ))
    rep = np.tile(sig, (n_per, 1))
    for j, a in enumerate(axes):
        exc[i0:i0 + rep.shape[0], _column(a)] = _amp(a, amplitude) * rep[:, j]
    t_end = lead_s + n_per * T
    segs = [{"kind": "manoeuvre", "name": "multisine", "t_start": 0.0, "t_end": d}]
    for j, a in enumerate(axes):
        segs.append({"kind": "sweep", "axis": a, "f_min_hz": float(harmonics[j][0] / T),
                     "f_max_hz": float(harmonics[j][-1] / T), "t_start": lead_s, "t_end": t_end,
                     "signal": "multisine", "period_s": T, "peak_factor": pfs[j],
                     "amplitude": _amp(a, amplitude)})
    params = {"axis": axis, "amplitude": amplitude, "f_min_hz": f0, "f_max_hz": f1, "duration_s": d,
              "period_s": T, "lead_s": lead_s, "tail_s": tail_s, "height_m": height_m}
    info = {"peak_factor": dict(zip(axes, pfs)), "harmonics": {a: h.tolist() for a, h in zip(axes, harmonics)},
            "n_periods": n_per}
    return _build("multisine", "orthogonal multisines (interleaved harmonics, Schroeder phases)", d, exc, segs,
                  params, height_m, info)


def _steps(name, pattern, axis, amplitude, pulse_s, duration_s, lead_s, height_m) -> Manoeuvre:
    p = _positive("pulse_s", pulse_s)
    axes = _axes(axis)
    width = sum(abs(n) for n in pattern) * p
    rest = max(lead_s, 2.0)

    def make(a, tt):
        sig = np.zeros_like(tt)
        t0 = 0.0
        for n in pattern:
            sig[(tt >= t0) & (tt < t0 + abs(n) * p)] = math.copysign(_amp(a, amplitude), n)
            t0 += abs(n) * p
        return sig, {}

    exc, blocks, total = _sequence(axes, [width + rest] * len(axes), make, lead_s)
    d = max(total, float(duration_s or 0.0))
    if duration_s is not None and duration_s < total:
        raise ParameterError(f"duration {duration_s:g} s is shorter than the {name} sequence ({total:g} s)",
                             where="duration_s")
    segs = [{"kind": "manoeuvre", "name": name, "axis": a, "t_start": s, "t_end": s + width,
             "signal": name, "pulse_s": p, "amplitude": _amp(a, amplitude)} for a, s, e, _ in blocks]
    params = {"axis": axis, "amplitude": amplitude, "pulse_s": p, "duration_s": d, "lead_s": lead_s,
              "height_m": height_m}
    return _build(name, f"{name} at the actuator", d, exc, segs, params, height_m)


def doublet(axis="lat", amplitude=None, pulse_s: float = 0.5, duration_s: float | None = None, lead_s: float = 2.0,
            height_m: float = SWEEP_HEIGHT_M) -> Manoeuvre:
    """Doublet: +A for pulse_s, -A for pulse_s, then back to trim (per axis, one after another)."""
    return _steps("doublet", (1, -1), axis, amplitude, pulse_s, duration_s, lead_s, height_m)


def three_two_one_one(axis="lat", amplitude=None, pulse_s: float = 0.3, duration_s: float | None = None,
                      lead_s: float = 2.0, height_m: float = SWEEP_HEIGHT_M) -> Manoeuvre:
    """3-2-1-1: +A for 3 dt, -A for 2 dt, +A for dt, -A for dt (dt = pulse_s)."""
    return _steps("3211", (3, -2, 1, -1), axis, amplitude, pulse_s, duration_s, lead_s, height_m)


def _min_jerk(tau):
    """Minimum-jerk blend s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 and its first two derivatives (tau in [0, 1])."""
    tau = np.clip(tau, 0.0, 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2
    dds = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return s, ds, dds


def paper_profile(duration_s: float = 120.0, hover_height_m: float = PAPER_HOVER_HEIGHT_M,
                  heading_deg: float = 273.5, skid_height_m: float = 0.20, hover_point_ne=(0.0, 0.0),
                  ground_s: float = 2.0, climb_s: float = 6.0, settle_s: float = 5.0, turn_s: float = 8.0,
                  land_s: float = 8.0, landed_s: float = 2.0) -> Manoeuvre:
    """The paper's flight (Sec. IV): take-off from the platform, climb to CG height 0.65 m, turn to 273.5 deg,
    hover, land. The heading turn takes the short way (273.5 deg = -86.5 deg). The landing reference ends
    3 cm below the skid-contact height so the helicopter settles on the ground.
    """
    d = _positive("duration_s", duration_s)
    fixed = ground_s + climb_s + settle_s + turn_s + land_s + landed_s
    hold = d - fixed
    if hold < 0:
        raise ParameterError(f"duration {d:g} s is shorter than the profile's fixed phases ({fixed:g} s)",
                             where="duration_s")
    psi_end = math.atan2(math.sin(math.radians(heading_deg)), math.cos(math.radians(heading_deg)))
    t = np.arange(int(round(d * REFERENCE_RATE_HZ)) + 1) / REFERENCE_RATE_HZ
    ref = np.zeros((t.size, 10))
    h0, h1 = skid_height_m, hover_height_m
    h_land = skid_height_m - 0.03
    pn, pe = hover_point_ne
    t_climb, t_turn = ground_s, ground_s + climb_s + settle_s
    t_land = t_turn + turn_s + hold
    phases = [("ground", 0.0, ground_s), ("takeoff", t_climb, t_climb + climb_s),
              ("hover", t_climb + climb_s, t_turn), ("turn", t_turn, t_turn + turn_s),
              ("hover", t_turn + turn_s, t_land), ("landing", t_land, t_land + land_s),
              ("ground", t_land + land_s, d)]
    # climb (and translation to the hover point)
    s, ds, dds = _min_jerk((t - t_climb) / climb_s)
    height = h0 + (h1 - h0) * s
    vz = (h1 - h0) * ds / climb_s
    az = (h1 - h0) * dds / climb_s**2
    ref[:, 0], ref[:, 3], ref[:, 6] = pn * s, pn * ds / climb_s, pn * dds / climb_s**2
    ref[:, 1], ref[:, 4], ref[:, 7] = pe * s, pe * ds / climb_s, pe * dds / climb_s**2
    # landing
    sl, dsl, ddsl = _min_jerk((t - t_land) / land_s)
    landing = t >= t_land
    height = np.where(landing, h1 + (h_land - h1) * sl, height)
    vz = np.where(landing, (h_land - h1) * dsl / land_s, vz)
    az = np.where(landing, (h_land - h1) * ddsl / land_s**2, az)
    ref[:, 2], ref[:, 5], ref[:, 8] = -height, -vz, -az
    st, _, _ = _min_jerk((t - t_turn) / turn_s)
    ref[:, 9] = psi_end * st
    segs = [{"kind": "phase", "name": n, "t_start": float(a), "t_end": float(b)} for n, a, b in phases if b > a]
    segs.insert(0, {"kind": "manoeuvre", "name": "paper_profile", "t_start": 0.0, "t_end": d})
    params = {"duration_s": d, "hover_height_m": h1, "heading_deg": heading_deg, "skid_height_m": skid_height_m,
              "hover_point_ne": list(hover_point_ne), "ground_s": ground_s, "climb_s": climb_s,
              "settle_s": settle_s, "turn_s": turn_s, "land_s": land_s, "landed_s": landed_s}
    return Manoeuvre("paper_profile", "take-off, climb to 0.65 m, turn to 273.5 deg, hover, land (paper Sec. IV)",
                     d, np.zeros((2, 4)), 1.0 / EXCITATION_RATE_HZ, ref, 1.0 / REFERENCE_RATE_HZ, segs, "ground",
                     params)


@dataclass(frozen=True)
class ManoeuvreInfo:
    build: Callable[..., Manoeuvre]
    description: str

    def accepts(self) -> set[str]:
        return set(inspect.signature(self.build).parameters)


#: name -> builder and one-line description (``heliid simulate --list``)
MANOEUVRES: dict[str, ManoeuvreInfo] = {
    "hover": ManoeuvreInfo(hover, "hold a hover point, no excitation"),
    "tischler_sweep": ManoeuvreInfo(tischler_sweep, "Tischler exponential sweep: 2 cycles at f_min, sweep to "
                                                    "f_max, back to trim (per axis)"),
    "ardupilot_chirp": ManoeuvreInfo(ardupilot_chirp, "ArduPilot SystemID chirp: dwell 2/f_start, exponential "
                                                      "sweep, raised-cosine fades (per axis)"),
    "multisine": ManoeuvreInfo(multisine, "orthogonal multisines on several axes at once (interleaved harmonics, "
                                          "Schroeder phases)"),
    "doublet": ManoeuvreInfo(doublet, "doublet (+A, -A) at the actuator"),
    "3211": ManoeuvreInfo(three_two_one_one, "3-2-1-1 step sequence at the actuator"),
    "paper_profile": ManoeuvreInfo(paper_profile, "paper Sec. IV: take-off, climb to 0.65 m, yaw turn to "
                                                  "273.5 deg, hover, landing"),
}


def build_manoeuvre(name: str, **kwargs: Any) -> Manoeuvre:
    """Build a registered manoeuvre; options it does not take are a clear error (None values are dropped)."""
    if name not in MANOEUVRES:
        raise ParameterError(f"unknown manoeuvre {name!r}; choose from {', '.join(MANOEUVRES)}", where="manoeuvre")
    info = MANOEUVRES[name]
    kw = {k: v for k, v in kwargs.items() if v is not None}
    extra = set(kw) - info.accepts()
    if extra:
        raise ParameterError(f"manoeuvre {name!r} does not take {', '.join(sorted(extra))}", where="manoeuvre")
    return info.build(**kw)
