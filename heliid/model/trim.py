"""Trim: the steady, non-turning flight condition of the nonlinear model (xdot = 0 except position).

Unknowns: roll and pitch attitude, flapping a_s and b_s, the gyro integrator yaw_int and the four controls.
Equations: the body accelerations (u, v, w, p, q, r), the flapping rates and the gyro integrator rate.
Newton on a central-difference Jacobian (least-squares steps, so a rank-deficient case such as a gyro with
k_i = 0 still converges), iterated until the residual is below 1e-12; the servo states are placed at their
commands so their rows vanish identically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from heliid.errors import TrimError
from heliid.model import params as P
from heliid.model.dynamics import rhs, rhs_outputs
from heliid.model.params import HelicopterParams
from heliid.model.rotations import rotation_nb
from heliid.model.states import INPUT_NAMES, N_OUTPUTS, N_STATES, OUTPUT_NAMES, STATE_NAMES

__all__ = ["trim", "TrimPoint", "rest_on_ground", "OGE_HEIGHT_M", "TRIM_TOL"]

OGE_HEIGHT_M = 1000.0   # height used for height=None: ground-effect factor 1 - 1e-7 there
TRIM_TOL = 1e-9         # acceptance threshold on the residual (m/s^2, rad/s^2, rad/s)
_ROWS = np.array([3, 4, 5, 9, 10, 11, 12, 13, 14])   # u v w p q r a_s b_s yaw_int


@dataclass
class TrimPoint:
    """A trimmed flight condition. ``x`` (23) and ``u`` (4) are absolute (SI, rad)."""

    x: np.ndarray
    u: np.ndarray
    residual: float                 # max |xdot| over all non-position rows
    thrust: float                   # N
    v_induced: float                # m/s, at the disc (ground effect applied)
    torque: float                   # N m
    tail_thrust: float              # N, anti-torque direction
    collective_pitch_rad: float     # k_col delta_col
    params: HelicopterParams
    flight_condition: dict[str, Any] = field(default_factory=dict)
    outputs: dict[str, float] = field(default_factory=dict)
    iterations: int = 0

    def state(self, name: str) -> float:
        return float(self.x[STATE_NAMES.index(name)])

    def summary(self) -> dict[str, float]:
        """Human-facing numbers (degrees for angles, as in printed tables)."""
        d = math.degrees
        return {
            "collective_pitch_deg": d(self.collective_pitch_rad),
            "tail_pitch_deg": d(self.params.k_ped * self.state("servo_ped")),
            "v_induced_m_s": self.v_induced,
            "thrust_N": self.thrust,
            "torque_N_m": self.torque,
            "power_W": self.outputs.get("power", float("nan")),
            "tail_thrust_N": self.tail_thrust,
            "phi_deg": d(self.state("phi")),
            "theta_deg": d(self.state("theta")),
            "a_s_deg": d(self.state("a_s")),
            "b_s_deg": d(self.state("b_s")),
            "k_ground": self.outputs.get("k_ground", float("nan")),
            "hub_height_m": self.outputs.get("hub_height", float("nan")),
            **{f"{n}_rad": float(v) for n, v in zip(INPUT_NAMES, self.u)},
            "residual": self.residual,
        }

    def to_dict(self) -> dict[str, Any]:
        """For MODEL.json's ``trim`` field: named states, inputs and the flight condition."""
        return {"x": dict(zip(STATE_NAMES, map(float, self.x))), "u": dict(zip(INPUT_NAMES, map(float, self.u))),
                "flight_condition": dict(self.flight_condition), "residual": self.residual,
                "outputs": dict(self.outputs)}


def _assemble(z, vel_ned, psi, pos_d, pv):
    """State and input vectors from the unknowns z = [phi, theta, a_s, b_s, yaw_int, lat, lon, col, ped]."""
    phi, theta, a_s, b_s, yaw_int, d_lat, d_lon, d_col, d_ped = z
    x = np.zeros(N_STATES)
    x[2] = pos_d
    x[3:6] = rotation_nb(phi, theta, psi).T @ vel_ned
    x[6], x[7], x[8] = phi, theta, psi
    x[12], x[13], x[14] = a_s, b_s, yaw_int
    x[15], x[16], x[18] = d_lat, d_lon, d_col
    x[17] = pv[P.P_GYRO_KP] * pv[P.P_GYRO_KA] * d_ped + yaw_int     # gyro output with r = 0 (eq. 17)
    return x, np.array([d_lat, d_lon, d_ped, d_col])


def _residual(z, vel_ned, psi, pos_d, wind, pv, xdot, out):
    x, u = _assemble(z, vel_ned, psi, pos_d, pv)
    rhs_outputs(x, u, wind, pv, xdot, out)
    return xdot[_ROWS].copy()


def trim(params: HelicopterParams, speed_n: float = 0.0, speed_e: float = 0.0, *, climb_rate: float = 0.0,
         height: float | None = None, wind_ned=(0.0, 0.0, 0.0), psi: float = 0.0) -> TrimPoint:
    """Trim for steady straight flight with NED ground velocity (speed_n, speed_e, -climb_rate) m/s.

    Arguments after speed_e are keyword-only (``trim(p, height=0.65)``), so a positional height cannot be
    taken for a climb rate.

    height : CG height above ground (m); None = out of ground effect (evaluated at ``OGE_HEIGHT_M``).
    wind_ned : steady wind (m/s, the air's NED velocity). psi : heading (rad).
    Raises TrimError when no trim exists within the servo limits or the solve does not converge.
    """
    pv = params.to_vector()
    pv_free = pv.copy()        # limits opened during the solve: a clipped servo would make J singular
    for i in (P.P_LAT_MIN, P.P_LON_MIN, P.P_PED_MIN, P.P_COL_MIN):
        pv_free[i] = -1e6
    for i in (P.P_LAT_MAX, P.P_LON_MAX, P.P_PED_MAX, P.P_COL_MAX):
        pv_free[i] = 1e6
    pos_d = -(OGE_HEIGHT_M if height is None else float(height))
    if height is not None and height <= params.skid_height:
        raise TrimError(f"height {height:g} m is at or below the skid height {params.skid_height:g} m: "
                        "the helicopter stands on the ground, there is no flight trim")
    vel_ned = np.array([speed_n, speed_e, -climb_rate], dtype=float)
    wind = np.asarray(wind_ned, dtype=float)
    xdot, out = np.empty(N_STATES), np.empty(N_OUTPUTS)
    # initial guess: hover collective from blade element with momentum inflow
    vi0 = math.sqrt(params.mass * params.g / (2 * params.rho * math.pi * params.R_mr**2))
    K = params.rho * params.omega_mr * params.R_mr**2 * params.a_mr * params.b_mr * params.c_mr / 4
    col0 = (params.mass * params.g / K + vi0) / (2 / 3 * params.omega_mr * params.R_mr) / params.k_col
    z = np.array([0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, col0, 0.0])
    scale = np.array([0.1, 0.1, 0.01, 0.01, 0.1, 0.1, 0.1, 0.01, 0.1])
    f = _residual(z, vel_ned, psi, pos_d, wind, pv_free, xdot, out)
    it = 0
    for it in range(1, 60):  # noqa: B007
        J = np.empty((len(z), len(z)))
        for j in range(len(z)):
            h = 1e-6 * scale[j]
            zp, zm = z.copy(), z.copy()
            zp[j] += h
            zm[j] -= h
            J[:, j] = (_residual(zp, vel_ned, psi, pos_d, wind, pv_free, xdot, out)
                       - _residual(zm, vel_ned, psi, pos_d, wind, pv_free, xdot, out)) / (2 * h)
        step = np.linalg.lstsq(J, -f, rcond=1e-12)[0]
        lam, fnorm = 1.0, np.max(np.abs(f))
        while True:  # backtracking keeps attitude guesses sane far from the solution
            zn = z + lam * step
            fn = _residual(zn, vel_ned, psi, pos_d, wind, pv_free, xdot, out)
            if np.max(np.abs(fn)) < fnorm or lam < 1e-3:
                break
            lam *= 0.5
        z, f = zn, fn
        if not np.all(np.isfinite(f)):
            break
        if np.max(np.abs(f)) < 1e-12 or (np.max(np.abs(lam * step)) < 1e-14 and np.max(np.abs(f)) < TRIM_TOL):
            break
    x, u = _assemble(z, vel_ned, psi, pos_d, pv)
    cond = {"speed_n": speed_n, "speed_e": speed_e, "climb_rate": climb_rate, "height": height,
            "wind_ned": [float(w) for w in wind], "psi": psi}
    rhs_outputs(x, u, wind, pv_free, xdot, out)
    residual = float(np.max(np.abs(xdot[3:])))
    if not np.isfinite(residual) or residual > TRIM_TOL:
        raise TrimError(f"no trim found for {_describe(cond)}: residual {residual:.3g} after {it} Newton steps "
                        "(the condition is probably outside the flight envelope)")
    _check_limits(params, x, u, z, cond)
    rhs_outputs(x, u, wind, pv, xdot, out)          # with the real limits (inside them: same values)
    residual = float(np.max(np.abs(xdot[3:])))
    if abs(z[0]) > math.radians(60) or abs(z[1]) > math.radians(60):
        raise TrimError(f"trim for {_describe(cond)} needs attitude phi {math.degrees(z[0]):.0f} deg, "
                        f"theta {math.degrees(z[1]):.0f} deg: outside the model's validity")
    names = dict(zip(OUTPUT_NAMES, map(float, out)))
    if names["ground_force"] > 0:
        raise TrimError(f"trim for {_describe(cond)} puts the skids on the ground (height too low)")
    return TrimPoint(x=x, u=u, residual=residual, thrust=names["thrust"], v_induced=names["v_induced"],
                     torque=names["torque"], tail_thrust=names["tail_thrust"],
                     collective_pitch_rad=params.k_col * u[3], params=params, flight_condition=cond,
                     outputs=names, iterations=it)


def _describe(cond: dict[str, Any]) -> str:
    h = "out of ground effect" if cond["height"] is None else f"height {cond['height']:g} m"
    return (f"ground velocity N {cond['speed_n']:g}, E {cond['speed_e']:g}, climb {cond['climb_rate']:g} m/s, "
            f"wind {cond['wind_ned']} m/s, {h}")


def _check_limits(params: HelicopterParams, x, u, z, cond) -> None:
    servo = {"col": x[18], "lat": x[15], "lon": x[16], "ped": x[17]}
    what = {"lat": "lateral cyclic", "lon": "longitudinal cyclic", "ped": "tail pitch", "col": "collective"}
    for ch, val in servo.items():
        lo, hi = getattr(params, f"servo_{ch}_min"), getattr(params, f"servo_{ch}_max")
        if not lo <= val <= hi:
            extra = " (beyond the thrust the rotor can give)" if ch == "col" and val > hi else ""
            raise TrimError(f"trim for {_describe(cond)} needs {what[ch]} servo {val:.4g} rad, outside its limits "
                            f"[{lo:g}, {hi:g}] rad{extra}")


def rest_on_ground(params: HelicopterParams, psi: float = 0.0, pos_n: float = 0.0, pos_e: float = 0.0,
                   delta_col: float = 0.0, balance_torque: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """State and controls of the helicopter standing level on its skids, rotor turning, cyclic and pedal 0.

    The CG sits ``skid_height`` minus the static sink m g / (4 skid_k) above the surface. balance_torque:
    set the gyro integrator (and tail servo) so that the tail rotor cancels the rotor torque, as a pilot
    would before lift-off. With zero collective and no profile drag this is an exact equilibrium; with
    profile drag the tail rotor's side force is held by the regularised friction, which creeps at a few
    mm/s (docs/model.md: regularised friction has no true stiction).
    """
    sink = params.mass * params.g / (4.0 * params.skid_k)
    x = np.zeros(N_STATES)
    x[0], x[1], x[2] = pos_n, pos_e, -(params.skid_height - sink)
    x[8] = psi
    x[18] = delta_col
    u = np.array([0.0, 0.0, 0.0, delta_col])
    if balance_torque:
        from scipy.optimize import brentq

        pv, xdot = params.to_vector(), np.empty(N_STATES)

        def yaw_acc(y):
            x[14] = x[17] = y
            rhs(x, u, np.zeros(3), pv, xdot)
            return xdot[11]

        lo, hi = params.servo_ped_min, params.servo_ped_max
        if yaw_acc(lo) * yaw_acc(hi) < 0:
            y = brentq(yaw_acc, lo, hi, xtol=1e-14, rtol=1e-14)
        else:
            y = 0.0
        x[14] = x[17] = y
    return x, u
