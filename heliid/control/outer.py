"""The model-free prescribed-performance position loop (paper eqs. 26-32), compiled for the flight loop.

Per axis i of the heading frame (x forward, y right, z down):

- position and velocity errors eps_p, eps_v are NED errors rotated into the heading frame by R_i
  (rotation about z by the measured heading; ERRATA row 31);
- ``e_i = (eps_vi + m_i eps_pi) / tau_i(t)`` (eq. 26, the paper's dot is a typo, ERRATA row 26), with the
  performance function ``tau_i(t) = (tau_i0 - tau_iinf) exp(-c_i t) + tau_iinf`` (eq. 27), t counted from
  the moment the loop engages (take-off or the first airborne step);
- tau_i0 is chosen at engagement as ``max(tau0_min_i, tau0_factor |eps_vi + m_i eps_pi|)`` so eq. 28
  holds by construction (the step records if the minimum had to be raised); tau_iinf = m_i * pos_allow_i
  so the steady error band of eq. 29 (|eps_pi| <= tau_iinf / m_i) is the allowed position error;
  ``m_i > c_i`` (eq. 29) is checked by :func:`check_outer_settings`;
- atanh(e_i) needs |e_i| < 1: e_i is clamped to +-e_max and every step with |e_i| >= e_max is counted as a
  violation of the prescribed bound (time of the first one recorded) — the bound did not hold;
- ``u_m = -K [atanh(e) + p R_i I_ned]`` with K = diag(k_i / ((1 - e_i^2) tau_i)) (eq. 31); the integral
  of atanh(e) is kept in NED axes (rotated back with R_i^T each step) so it survives heading changes, is
  clamped to +-integral_max and frozen while the command saturates (anti-windup);
- u_m is a desired specific-force correction (m/s^2). The reference acceleration and gravity are fed
  forward: ``f = u_m + R_i acc_ref - g e_z`` (specific force needed, heading frame);
- eq. 32 in our sign convention (thrust along body -z, 3-2-1 Euler angles): ``phi_out = asin(f_y/|f|)``,
  ``theta_out = atan2(-f_x, -f_z)``, ``psi_out = psi_ref`` and the body-z specific force ``-|f|``, mapped
  to collective by the thrust model ``delta_col = col_trim + (|f| - f_trim) / (-Z_col)`` (f_trim = T_trim/m,
  Z_col = d(w_dot)/d(delta_col) from the model). phi_out and theta_out are tilts relative to the trim
  attitude (the hover trim already leans to balance the tail rotor's side force).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

# the compiled steps live in heliid.control.flight (one module, so numba's on-disk cache never goes stale
# when a helper changes); they are re-exported here as the home of eqs. 26-32
from heliid.control.flight import attitude_from_force, ppc_force  # noqa: E402,F401
from heliid.errors import SynthesisError

__all__ = ["OuterLoopSettings", "check_outer_settings", "performance_function", "ppc_force", "attitude_from_force"]


@dataclass
class OuterLoopSettings:
    """Gains and bounds of the prescribed-performance loop (paper defaults: m, c, k, p of Sec. III-C)."""

    m: list[float] = field(default_factory=lambda: [1.7, 1.6, 3.5])      # 1/s
    c: list[float] = field(default_factory=lambda: [1.1, 1.1, 1.1])      # 1/s, convergence rate (eq. 27)
    # k_z = 0.4, not the paper's 0.06: our u_m is a specific force (m/s^2) mapped to collective by the thrust
    # model, and with 0.06 the vertical loop (K(0) = k/tau_inf = 0.21 1/s^2 per unit atanh) is too weak for
    # the 3 m/s fan gust's vertical turbulence: |e_z| reached the clamp in every phase of the paper
    # scenario (792 of 11600 airborne steps, truth e_z up to 2) - a real funnel exit, not a counting artefact
    k: list[float] = field(default_factory=lambda: [0.16, 0.13, 0.4])    # m/s (K = k / ((1 - e^2) tau))
    p: list[float] = field(default_factory=lambda: [0.3, 0.4, 0.7])      # 1/s, integral gain (eq. 31)
    # z: 0.12 m (tau_z_inf = 0.42 m/s, was 0.08 m -> 0.28 m/s): the band |eps_v + m eps_p| <= tau_inf (eq. 29)
    # must also hold the velocity fluctuation - RTK noise 5 cm + 5 cm/s gives sqrt(0.05^2 + (3.5*0.05)^2)
    # = 0.18 m/s (1 sigma) on the raw measurement, and the gust adds ~0.15 m/s: 0.28 m/s was < 2 sigma
    pos_allow_m: list[float] = field(default_factory=lambda: [0.3, 0.3, 0.12])  # steady band -> tau_inf
    tau0_min: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])  # m/s (z: lift-off transient)
    tau0_factor: float = 1.5
    e_max: float = 0.995            # atanh argument clamp
    # p_i * integral is clamped to integral_share * atanh(e_max): the proportional barrier term can then
    # always override a wound-up integral (K(e) multiplies both, so a larger integral would flip the sign
    # of the correction right at the bound)
    integral_share: float = 0.5
    tilt_max_rad: float = 0.35
    spec_min_m_s2: float = 3.0      # body-z specific-force range the thrust model may ask for
    spec_max_m_s2: float = 16.0

    @property
    def tau_inf(self) -> list[float]:
        return [mi * a for mi, a in zip(self.m, self.pos_allow_m)]

    @property
    def integral_max(self) -> list[float]:
        lim = self.integral_share * math.atanh(self.e_max)
        return [lim / pi if pi > 0 else 0.0 for pi in self.p]

    def to_dict(self) -> dict:
        return {**asdict(self), "tau_inf": self.tau_inf, "integral_max": self.integral_max}

    @classmethod
    def from_dict(cls, d: dict | None) -> "OuterLoopSettings":
        d = dict(d or {})
        d.pop("tau_inf", None)
        d.pop("integral_max", None)
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise SynthesisError(f"unknown outer-loop settings {', '.join(unknown)}; known: {', '.join(sorted(known))}",
                                 where="outer")
        s = cls(**d)
        for name in ("m", "c", "k", "p", "pos_allow_m", "tau0_min"):
            v = getattr(s, name)
            if not (isinstance(v, (list, tuple)) and len(v) == 3):
                raise SynthesisError(f"outer.{name} must be a list of 3 numbers (x, y, z)", where="outer")
            setattr(s, name, [float(x) for x in v])
        return s


def check_outer_settings(s: OuterLoopSettings) -> None:
    """The design-time conditions of eqs. 28-29 and sane bounds; SynthesisError (one line) otherwise."""
    axes = "xyz"
    for i in range(3):
        if not s.m[i] > s.c[i]:  # eq. 29
            raise SynthesisError(f"outer loop axis {axes[i]}: m = {s.m[i]:g} must exceed c = {s.c[i]:g} (eq. 29)",
                                 where="outer")
        if not s.tau_inf[i] > 0:  # eq. 28
            raise SynthesisError(f"outer loop axis {axes[i]}: tau_inf = m * pos_allow must be > 0 (eq. 28)",
                                 where="outer")
        if not (s.k[i] > 0 and s.p[i] >= 0 and s.c[i] > 0 and s.tau0_min[i] > s.tau_inf[i]):
            raise SynthesisError(f"outer loop axis {axes[i]}: need k > 0, p >= 0, c > 0, tau0_min > tau_inf",
                                 where="outer")
    if not (0 < s.e_max < 1 and s.tau0_factor > 1 and 0 < s.tilt_max_rad < 1.2
            and 0 < s.spec_min_m_s2 < s.spec_max_m_s2 and 0 <= s.integral_share < 1):
        raise SynthesisError("outer loop: need 0 < e_max < 1, tau0_factor > 1, 0 < tilt_max < 1.2 rad, "
                             "0 < spec_min < spec_max, 0 <= integral_share < 1", where="outer")


def performance_function(t, tau0, tau_inf, c):
    """tau(t) of eq. 27 (numpy, for tests and plots)."""
    return (np.asarray(tau0) - tau_inf) * np.exp(-np.asarray(c) * t) + tau_inf  # eq. 27
