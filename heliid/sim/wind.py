"""Wind fields: NED wind velocity (m/s, the air's velocity) sampled on a uniform time grid.

The simulator interpolates the grid linearly at each RK4 stage and holds the last value beyond its end.
Directions are given as ``toward_deg``: the NED azimuth the air moves *toward* (0 = north, 90 = east).
The wind is uniform in space (the helicopter holds a point; a fan jet's spatial profile is not modelled).

- :func:`steady` and :func:`one_minus_cos` (discrete gust, up and back down over ``length_s``);
- :func:`fan_gust`: the paper's fan (ERRATA: 1-cos ramp to 3 m/s, hold, ramp down, plus 10-20 %
  band-limited turbulence);
- :func:`dryden`: MIL-F-8785C low-altitude Dryden turbulence (formulas in docs/simulator.md), frozen
  field convected at max(mean wind, 1 m/s) so hover still sees turbulence; exact discretization of the
  shaping filters (matrix exponential, Van Loan covariance, stationary start);
- :func:`gust_test`: fan switched on and off, or its speed swept, with ``anemometer=True`` so the
  measured wind is logged (``wind`` table) for identifying E' (eq. 18).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.linalg import expm, solve_discrete_lyapunov

from heliid.errors import ParameterError

FT = 0.3048
WIND_RATE_HZ = 100.0


@dataclass
class WindField:
    """NED wind (n, 3) on the grid t = i * dt; ``anemometer`` logs the measured wind during the flight."""

    name: str
    description: str
    dt: float
    values: np.ndarray
    anemometer: bool = False
    segments: list[dict] = field(default_factory=list)
    params: dict = field(default_factory=dict)

    def at(self, t) -> np.ndarray:
        """Wind at times t (s), interpolated as the simulator does (held beyond the grid)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        grid = np.arange(self.values.shape[0]) * self.dt
        return np.column_stack([np.interp(t, grid, self.values[:, j]) for j in range(3)])

    def to_dict(self) -> dict:
        return {"name": self.name, "description": self.description, "anemometer": self.anemometer,
                "dt": self.dt, "params": self.params}


def _dir(toward_deg: float) -> np.ndarray:
    a = math.radians(toward_deg)
    return np.array([math.cos(a), math.sin(a), 0.0])


def _check(name: str, value: float, positive: bool = False) -> float:
    v = float(value)
    if not math.isfinite(v) or (positive and v <= 0) or (not positive and v < 0):
        raise ParameterError(f"{name} must be {'positive' if positive else 'non-negative'}, got {value}",
                             where=f"wind.{name}")
    return v


def _grid(duration_s: float, dt: float) -> np.ndarray:
    return np.arange(int(math.ceil(_check("duration_s", duration_s, True) / dt)) + 1) * dt


def none() -> WindField:
    """Still air."""
    return WindField("none", "still air", 1.0, np.zeros((1, 3)))


def steady(speed_m_s: float = 2.0, toward_deg: float = 0.0, down_m_s: float = 0.0) -> WindField:
    """Constant wind of speed_m_s blowing toward toward_deg, plus a vertical component (positive down)."""
    v = _check("speed_m_s", speed_m_s) * _dir(toward_deg)
    v[2] = float(down_m_s)
    return WindField("steady", f"steady {speed_m_s:g} m/s toward {toward_deg:g} deg", 1.0, v[None, :].copy(),
                     params={"speed_m_s": speed_m_s, "toward_deg": toward_deg, "down_m_s": down_m_s})


def one_minus_cos_profile(t, t_start_s: float, length_s: float) -> np.ndarray:
    """0.5 (1 - cos(2 pi (t - t0) / length)) inside [t0, t0 + length], else 0 (peak 1 at mid-gust)."""
    tau = (np.asarray(t, dtype=float) - t_start_s) / length_s
    return np.where((tau >= 0) & (tau <= 1), 0.5 * (1 - np.cos(2 * math.pi * tau)), 0.0)


def one_minus_cos(amplitude_m_s: float = 3.0, t_start_s: float = 5.0, length_s: float = 2.0,
                  toward_deg: float = 0.0, down_fraction: float = 0.0, dt: float = 1.0 / WIND_RATE_HZ) -> WindField:
    """Discrete 1-cos gust: rises to amplitude_m_s at mid-gust and back to zero over length_s."""
    a = _check("amplitude_m_s", amplitude_m_s)
    L = _check("length_s", length_s, True)
    t = _grid(t_start_s + L + 1.0, dt)
    prof = one_minus_cos_profile(t, t_start_s, L)
    d = _dir(toward_deg)
    d[2] = float(down_fraction)
    seg = [{"kind": "gust", "name": "one_minus_cos", "t_start": t_start_s, "t_end": t_start_s + L}]
    return WindField("one_minus_cos", f"1-cos gust {a:g} m/s over {L:g} s toward {toward_deg:g} deg", dt,
                     a * prof[:, None] * d[None, :], segments=seg,
                     params={"amplitude_m_s": a, "t_start_s": t_start_s, "length_s": L, "toward_deg": toward_deg,
                             "down_fraction": down_fraction})


def _band_limited(rng: np.random.Generator, n: int, dt: float, bandwidth_hz: float) -> np.ndarray:
    """Unit-variance first-order (Gauss-Markov) noise, corner bandwidth_hz, exact discretization, stationary."""
    a = math.exp(-2 * math.pi * bandwidth_hz * dt)
    e = rng.standard_normal((n, 3)) * math.sqrt(1 - a * a)
    out = np.empty((n, 3))
    out[0] = rng.standard_normal(3)
    for i in range(1, n):
        out[i] = a * out[i - 1] + e[i]
    return out


def _ramp_hold(t, t_on: float, ramp_s: float, hold_s: float) -> np.ndarray:
    """1-cos ramp up over ramp_s, hold, 1-cos ramp down over ramp_s: 0..1."""
    up = np.clip((t - t_on) / ramp_s, 0, 1)
    down = np.clip((t - t_on - ramp_s - hold_s) / ramp_s, 0, 1)
    return 0.5 * (1 - np.cos(math.pi * up)) - 0.5 * (1 - np.cos(math.pi * down))


def fan_gust(peak_m_s: float = 3.0, toward_deg: float = 90.0, t_on_s: float = 10.0, ramp_s: float = 3.0,
             hold_s: float = 30.0, turbulence: float = 0.15, bandwidth_hz: float = 2.0, duration_s: float | None = None,
             seed: int = 0, anemometer: bool = False, dt: float = 1.0 / WIND_RATE_HZ) -> WindField:
    """The paper's fan: 1-cos spin-up to peak_m_s, hold, 1-cos spin-down, plus band-limited turbulence.

    Turbulence intensity ``turbulence`` (0.10-0.20 per ERRATA) is relative to the current mean jet speed:
    along the jet at full intensity, across and vertical at half (a jet's turbulence is mostly axial).
    """
    p = _check("peak_m_s", peak_m_s)
    i_t = _check("turbulence", turbulence)
    ramp = _check("ramp_s", ramp_s, True)
    end = t_on_s + 2 * ramp + _check("hold_s", hold_s)
    t = _grid(duration_s if duration_s is not None else end + 2.0, dt)
    mean = p * _ramp_hold(t, t_on_s, ramp, hold_s)
    n = _band_limited(np.random.default_rng(seed), t.size, dt, _check("bandwidth_hz", bandwidth_hz, True))
    d = _dir(toward_deg)
    c = np.array([-d[1], d[0], 0.0])
    along = mean * (1 + i_t * n[:, 0])
    values = along[:, None] * d + (0.5 * i_t * mean * n[:, 1])[:, None] * c
    values[:, 2] = 0.5 * i_t * mean * n[:, 2]
    seg = [{"kind": "gust", "name": "fan", "t_start": t_on_s, "t_end": end, "peak_m_s": p}]
    return WindField("fan", f"fan gust {p:g} m/s toward {toward_deg:g} deg, {100 * i_t:g} % turbulence", dt, values,
                     anemometer, seg,
                     {"peak_m_s": p, "toward_deg": toward_deg, "t_on_s": t_on_s, "ramp_s": ramp, "hold_s": hold_s,
                      "turbulence": i_t, "bandwidth_hz": bandwidth_hz, "seed": seed})


# ------------------------------------------------------------------------------------------ Dryden
def dryden_scales(height_m: float, w20_m_s: float) -> dict:
    """MIL-F-8785C low-altitude scales (h floored at 10 ft): L_u = L_v, L_w (m) and sigma_u = sigma_v, sigma_w."""
    h_ft = max(height_m / FT, 10.0)
    L_w = h_ft * FT
    L_u = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * FT
    sigma_w = 0.1 * w20_m_s
    sigma_u = sigma_w / (0.177 + 0.000823 * h_ft) ** 0.4
    return {"L_u": L_u, "L_v": L_u, "L_w": L_w, "sigma_u": sigma_u, "sigma_v": sigma_u, "sigma_w": sigma_w}


def dryden_psd(omega, sigma: float, L: float, V: float, component: str) -> np.ndarray:
    """One-sided Dryden PSD (m^2/s^2 per rad/s over omega >= 0): u form or v/w form, temporal (omega = Omega V)."""
    w = np.asarray(omega, dtype=float)
    x = (L * w / V) ** 2
    if component == "u":
        return sigma**2 * 2 * L / (math.pi * V) / (1 + x)
    return sigma**2 * L / (math.pi * V) * (1 + 3 * x) / (1 + x) ** 2


def _shaping_filter(sigma: float, L: float, V: float, component: str):
    """State space (A, B, C) of the Dryden shaping filter driven by white noise of unit one-sided PSD."""
    a = L / V
    if component == "u":  # sigma sqrt(2L/(pi V)) / (1 + a s)
        K = sigma * math.sqrt(2 * L / (math.pi * V))
        return np.array([[-1 / a]]), np.array([[K / a]]), np.array([[1.0]])
    # sigma sqrt(L/(pi V)) (1 + sqrt3 a s) / (1 + a s)^2, controllable canonical form
    K = sigma * math.sqrt(L / (math.pi * V))
    A = np.array([[0.0, 1.0], [-1 / a**2, -2 / a]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[K / a**2, K * math.sqrt(3) / a]])
    return A, B, C


def _discretize(A, B, q: float, dt: float):
    """Exact discretization of dx = A x dt + B dW (spectral density q): Phi, Qd (Van Loan)."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = q * B @ B.T
    M[n:, n:] = A.T
    E = expm(M * dt)
    Phi = E[n:, n:].T
    Qd = Phi @ E[:n, n:]
    return Phi, 0.5 * (Qd + Qd.T)


@njit(cache=True)
def _recursion(Phi, e, C, x0):  # pragma: no cover - compiled
    """y_k = C x_k, x_{k+1} = Phi x_k + e_k."""
    n, m = e.shape
    x = x0.copy()
    xn = np.empty(m)
    out = np.empty(n)
    for k in range(n):
        acc = 0.0
        for j in range(m):
            acc += C[j] * x[j]
        out[k] = acc
        for i in range(m):
            acc = e[k, i]
            for j in range(m):
                acc += Phi[i, j] * x[j]
            xn[i] = acc
        for i in range(m):
            x[i] = xn[i]
    return out


def _filtered(rng, A, B, C, dt: float, n: int) -> np.ndarray:
    # unit one-sided PSD per rad/s <=> two-sided 1/2 per rad/s <=> autocorrelation pi delta(tau)
    Phi, Qd = _discretize(A, B, math.pi, dt)
    m = A.shape[0]
    Lq = np.linalg.cholesky(Qd + 1e-300 * np.eye(m)) if m > 1 else np.sqrt(Qd)
    P = solve_discrete_lyapunov(Phi, Qd)  # stationary start: no transient
    x0 = np.linalg.cholesky(P + 1e-18 * np.eye(m)) @ rng.standard_normal(m)
    e = rng.standard_normal((n, m)) @ Lq.T
    return _recursion(np.ascontiguousarray(Phi), np.ascontiguousarray(e), np.ascontiguousarray(C[0]), x0)


def dryden(w20_m_s: float = 7.7, height_m: float = 0.65, duration_s: float = 600.0, seed: int = 0,
           mean_speed_m_s: float = 0.0, toward_deg: float = 0.0, v_floor_m_s: float = 1.0,
           airspeed_m_s: float | None = None, dt: float = 1.0 / WIND_RATE_HZ) -> WindField:
    """MIL-F-8785C low-altitude Dryden turbulence plus an optional mean wind along toward_deg.

    w20_m_s is the wind speed at 20 ft (light 7.7, moderate 15.4, severe 23.1 m/s); sigma_w = 0.1 W20.
    The u component lies along the mean wind (toward_deg), v across, w vertical (positive down).
    The frozen field is convected past the helicopter at its airspeed: V = max(airspeed_m_s, v_floor_m_s),
    with airspeed_m_s defaulting to the mean wind speed (a hovering helicopter); the floor keeps hover
    turbulence finite (ERRATA: about 1 m/s).
    """
    _check("w20_m_s", w20_m_s)
    air = _check("mean_speed_m_s", mean_speed_m_s) if airspeed_m_s is None else _check("airspeed_m_s", airspeed_m_s)
    V = max(air, _check("v_floor_m_s", v_floor_m_s, True))
    sc = dryden_scales(_check("height_m", height_m), w20_m_s)
    t = _grid(duration_s, dt)
    rng = np.random.default_rng(seed)
    comps = {}
    for c, L, s in (("u", sc["L_u"], sc["sigma_u"]), ("v", sc["L_v"], sc["sigma_v"]), ("w", sc["L_w"], sc["sigma_w"])):
        if s == 0:
            comps[c] = np.zeros(t.size)
        else:
            comps[c] = _filtered(rng, *_shaping_filter(s, L, V, "u" if c == "u" else "vw"), dt, t.size)
    d = _dir(toward_deg)
    cross = np.array([-d[1], d[0], 0.0])
    values = (mean_speed_m_s + comps["u"])[:, None] * d + comps["v"][:, None] * cross
    values[:, 2] = comps["w"]
    params = {"w20_m_s": w20_m_s, "height_m": height_m, "duration_s": duration_s, "seed": seed,
              "mean_speed_m_s": mean_speed_m_s, "toward_deg": toward_deg, "v_floor_m_s": v_floor_m_s,
              "convection_speed_m_s": V, **sc}
    return WindField("dryden", f"Dryden MIL-F-8785C, W20 = {w20_m_s:g} m/s at h = {height_m:g} m", dt, values,
                     params=params)


def gust_test(kind: str = "steps", peak_m_s: float = 3.0, toward_deg: float = 90.0, duration_s: float = 120.0,
              t_start_s: float = 5.0, on_s: float = 8.0, off_s: float = 6.0, ramp_s: float = 1.5,
              f_min_hz: float = 0.02, f_max_hz: float = 0.5, turbulence: float = 0.10, bandwidth_hz: float = 2.0,
              seed: int = 0, dt: float = 1.0 / WIND_RATE_HZ) -> WindField:
    """Gust-injection test for E': the fan switched on and off ("steps") or its speed swept ("sweep").

    The anemometer is on: the flight logs the measured wind (``wind`` table). "sweep" varies the fan
    speed as peak/2 (1 - cos(phase)) with the phase's frequency rising exponentially f_min -> f_max.
    """
    p = _check("peak_m_s", peak_m_s)
    t = _grid(duration_s, dt)
    segs = []
    if kind == "steps":
        prof = np.zeros_like(t)
        t0 = t_start_s
        while t0 + 2 * ramp_s + on_s <= duration_s:
            prof += _ramp_hold(t, t0, ramp_s, on_s)
            segs.append({"kind": "gust", "name": "fan_on", "t_start": t0, "t_end": t0 + 2 * ramp_s + on_s})
            t0 += 2 * ramp_s + on_s + off_s
    elif kind == "sweep":
        T = duration_s - t_start_s - 2.0
        if T <= 0:
            raise ParameterError(f"duration {duration_s:g} s leaves no time for the fan-speed sweep", where="gust_test")
        w0, w1 = 2 * math.pi * f_min_hz, 2 * math.pi * f_max_hz
        tau = np.clip(t - t_start_s, 0, T)
        B = math.log(w1 / w0)
        phase = w0 * T / B * (np.exp(B * tau / T) - 1)
        prof = np.where((t >= t_start_s) & (t <= t_start_s + T), 0.5 * (1 - np.cos(phase)), 0.0)
        segs.append({"kind": "gust", "name": "fan_sweep", "t_start": t_start_s, "t_end": t_start_s + T,
                     "f_min_hz": f_min_hz, "f_max_hz": f_max_hz})
    else:
        raise ParameterError(f"unknown gust test kind {kind!r}; expected steps or sweep", where="gust_test")
    mean = p * prof
    n = _band_limited(np.random.default_rng(seed), t.size, dt, bandwidth_hz)
    d = _dir(toward_deg)
    c = np.array([-d[1], d[0], 0.0])
    i_t = _check("turbulence", turbulence)
    values = (mean * (1 + i_t * n[:, 0]))[:, None] * d + (0.5 * i_t * mean * n[:, 1])[:, None] * c
    values[:, 2] = 0.5 * i_t * mean * n[:, 2]
    return WindField("gust_test", f"gust-injection test ({kind}), fan {p:g} m/s toward {toward_deg:g} deg", dt, values,
                     True, segs, {"kind": kind, "peak_m_s": p, "toward_deg": toward_deg, "duration_s": duration_s,
                                  "t_start_s": t_start_s, "on_s": on_s, "off_s": off_s, "ramp_s": ramp_s,
                                  "f_min_hz": f_min_hz, "f_max_hz": f_max_hz, "turbulence": i_t, "seed": seed})
