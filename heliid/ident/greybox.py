"""Grey-box output error on the nonlinear model's physical parameters, simulating with heliid.sim.

The parameters (any numeric field of :class:`heliid.model.HelicopterParams`: ``k_beta``, ``lock_number``,
``k_lat``, ``k_lon``, ``k_col``, ``a_mr``, ``S_fx``..., ``gyro_kp``..., ``ge_scale``) are estimated by
minimising ``J = 1/2 sum v' R^-1 v`` between the measured outputs and the outputs of the nonlinear model
flown by the simulator (:func:`heliid.sim.simulate_batch`) with the **recorded actuator commands** played
back open loop (:class:`PlaybackController`) and the measured wind, if logged.

Unstable hover. The bare helicopter diverges within seconds, so the record is cut into windows of
``window_s`` (default 2 s) and every window is flown from that window's measured state (multiple-shooting
style): position and velocity from the flight-path reconstruction (:func:`reconstruct_flight_path`: GPS
fixes fused with the accelerometers), attitude and rates as measured; servo positions and rates by running the
servo model (``servo_wn``, ``servo_zeta``) over the recorded commands (cyclic and collective); the hidden
flapping angles ``a_s, b_s`` and the tail-servo position solved (3x3 Newton on the model's right-hand side)
so that the model's roll, pitch and yaw accelerations at the window start equal the measured ones
(Savitzky-Golay derivatives of p, q, r), the gyro integrator ``yaw_int`` from the tail servo settled on its
command (eq. 17). The first ``settle_s`` of each window are left out of the cost.

Optimiser: Gauss-Newton / Levenberg-Marquardt on relative parameters ``theta_i = value_i / start_i - 1``
with forward-difference sensitivities, all windows of all parameter perturbations in one
``simulate_batch`` call per iteration (compiled, parallel). R (diagonal) is re-estimated from the
residuals each iteration. Cramer-Rao bounds and correlations come from the Fisher information
``M = S' R^-1 S`` at the optimum, by default as the window-cluster sandwich ``M^-1 [sum_w g_w g_w'] M^-1``
(residuals correlated within each window and across outputs; Morelli's per-output correction and the plain
Fisher bounds are kept beside it). Constant output biases (IMU biases, sensor offsets) are projected out of
the residual. A window whose simulation touches the ground is cut at the contact.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from numba import njit

from heliid.errors import IdentificationError
from heliid.ident.time import smooth_derivative
from heliid.ident.verify import flight_table

__all__ = ["GreyBox", "GreyBoxResult", "PlaybackController", "DEFAULT_GREYBOX_PARAMS", "reconstruct_flight_path",
           "flight_path_table"]

DEFAULT_GREYBOX_PARAMS = ("k_beta", "lock_number", "k_lat", "k_lon", "ge_scale")
DEFAULT_OUTPUTS = ("phi", "theta", "p", "q", "r", "az")
INPUTS = ("delta_lat", "delta_lon", "delta_ped", "delta_col")


# ------------------------------------------------------------------------------------------ playback
@njit(cache=True)
def _playback_step(t, meas, ref, state, params, u_out):  # pragma: no cover - compiled
    """params = [t0, dt, n, cmd_0(4), cmd_1(4), ...]: the recorded command at t (zero-order hold)."""
    n = int(params[2])
    k = int(math.floor((t - params[0]) / params[1] + 1e-6))
    if k < 0:
        k = 0
    elif k > n - 1:
        k = n - 1
    for i in range(4):
        u_out[i] = params[3 + 4 * k + i]


class PlaybackController:
    """A heliid.sim Controller that plays back recorded actuator commands (absolute, rad) open loop."""

    name = "playback"
    log_channels: list[str] = []
    step_fn = _playback_step

    def __init__(self, commands: np.ndarray, dt: float, t0: float = 0.0):
        self.commands = np.ascontiguousarray(np.asarray(commands, dtype=np.float64).reshape(-1, 4))
        self.dt, self.t0 = float(dt), float(t0)
        self.rate_hz = 1.0 / self.dt

    def initial_state(self, trim) -> np.ndarray:
        return np.zeros(1)

    def params_vector(self) -> np.ndarray:
        return np.ascontiguousarray(np.r_[self.t0, self.dt, len(self.commands), self.commands.ravel()])

    def describe(self) -> dict:
        return {"name": self.name, "rate_hz": self.rate_hz, "class": "PlaybackController",
                "samples": int(len(self.commands))}


# ------------------------------------------------------------------------------------------ helpers
def _servo_states(cmd: np.ndarray, dt: float, wn: float, zeta: float, order: int) -> np.ndarray:
    """Servo positions and rates (N, 4, 2) from the command history (exact ZOH discretisation)."""
    import scipy.linalg

    if order == 1:
        A = np.array([[-wn, 0.0], [0.0, -1.0]])
        B = np.array([wn, 0.0])
    else:
        A = np.array([[0.0, 1.0], [-wn * wn, -2 * zeta * wn]])
        B = np.array([0.0, wn * wn])
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2] = A, B
    E = scipy.linalg.expm(M * dt)
    Phi, Gam = E[:2, :2], E[:2, 2]
    out = np.zeros((len(cmd), 4, 2))
    x = np.column_stack([cmd[0], np.zeros(4)])  # start settled on the first command
    for k in range(len(cmd)):
        out[k] = x
        x = x @ Phi.T + np.outer(cmd[k], Gam)
    return out


def _hidden_states(x: np.ndarray, u: np.ndarray, wind: np.ndarray, pvec: np.ndarray, target: np.ndarray,
                   params: Any) -> np.ndarray:
    """The unmeasured a_s, b_s (12, 13) and tail-servo position (17) such that the model's (p', q', r')
    equal ``target`` (3x3 Newton on rhs); the gyro integrator then follows from the servo being settled on
    its command ``kp (Ka delta_ped - r) + yaw_int`` (eq. 17), and the tail-servo rate is taken as 0."""
    from heliid.model import rhs

    idx = [12, 13, 17]
    xd = np.zeros(23)
    x = x.copy()
    for _ in range(12):
        rhs(x, u, wind, pvec, xd)
        f = xd[9:12] - target
        if np.max(np.abs(f)) < 1e-8:
            break
        J = np.zeros((3, 3))
        for j, i in enumerate(idx):
            xp = x.copy()
            h = 1e-6
            xp[i] += h
            xdp = np.zeros(23)
            rhs(xp, u, wind, pvec, xdp)
            J[:, j] = (xdp[9:12] - xd[9:12]) / h
        try:
            step = np.linalg.solve(J, f)
        except np.linalg.LinAlgError:
            break
        x[idx] -= np.clip(step, -0.05, 0.05)
    x[14] = x[17] - params.gyro_kp * (params.gyro_Ka * u[2] - x[11])  # eq. 17
    x[21] = 0.0
    return x


# ------------------------------------------------------------------------------------------ flight path
@njit(cache=True)
def _kinematic_rts(acc, meas_idx, meas, dt, q_acc, q_bias, r_pos, r_vel, p0_bias):  # pragma: no cover
    """Fixed-interval (Rauch-Tung-Striebel) smoother of one NED axis: state [position, velocity, accelerometer
    bias], driven by the measured inertial acceleration ``acc`` (N,), updated by position and velocity fixes
    ``meas`` (M, 2) at samples ``meas_idx``. Returns the smoothed (N, 3) states."""
    n = len(acc)
    F = np.array([[1.0, dt, -0.5 * dt * dt], [0.0, 1.0, -dt], [0.0, 0.0, 1.0]])
    # white acceleration noise of spectral density q_acc and bias random walk q_bias, integrated exactly
    Q = np.zeros((3, 3))
    Q[0, 0] = q_acc * dt ** 3 / 3.0
    Q[0, 1] = Q[1, 0] = q_acc * dt * dt / 2.0
    Q[1, 1] = q_acc * dt
    Q[2, 2] = q_bias * dt
    xf = np.zeros((n, 3))
    Pf = np.zeros((n, 3, 3))
    xp_all = np.zeros((n, 3))
    Pp_all = np.zeros((n, 3, 3))
    x = np.array([meas[0, 0], meas[0, 1], 0.0])
    P = np.diag(np.array([r_pos, r_vel, p0_bias]))
    j = 0
    H = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    Rm = np.diag(np.array([r_pos, r_vel]))
    for k in range(n):
        if k > 0:
            # the acceleration linear between samples (exact integration; a forward rectangle would put the
            # velocity half a sample late, 1 cm/s in the benchmark's 2 Hz heave motion)
            a0, a1 = acc[k - 1], acc[k]
            x = F @ x + np.array([dt * dt * (2.0 * a0 + a1) / 6.0, 0.5 * dt * (a0 + a1), 0.0])
            P = F @ P @ F.T + Q
        xp_all[k] = x
        Pp_all[k] = P
        while j < len(meas_idx) and meas_idx[j] == k:
            S = H @ P @ H.T + Rm
            K = P @ H.T @ np.linalg.inv(S)
            x = x + K @ (meas[j] - H @ x)
            P = (np.eye(3) - K @ H) @ P
            P = 0.5 * (P + P.T)
            j += 1
        xf[k] = x
        Pf[k] = P
    xs = np.zeros((n, 3))
    xs[n - 1] = xf[n - 1]
    for k in range(n - 2, -1, -1):
        C = Pf[k] @ F.T @ np.linalg.inv(Pp_all[k + 1])
        xs[k] = xf[k] + C @ (xs[k + 1] - xp_all[k + 1])
    return xs


def _euler_to_rnb(phi, theta, psi):
    """Body-to-NED rotation matrices (N, 3, 3) (eq. 2)."""
    sf, cf, st, ct, ss, cs = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta), np.sin(psi), np.cos(psi)
    return np.stack([np.stack([ct * cs, sf * st * cs - cf * ss, cf * st * cs + sf * ss], -1),
                     np.stack([ct * ss, sf * st * ss + cf * cs, cf * st * ss - sf * cs], -1),
                     np.stack([-st, sf * ct, cf * ct], -1)], -2)


def reconstruct_flight_path(df, gps_times: np.ndarray | None = None, gps_hz: float | None = None,
                            gps_pos_noise_m: float = 0.05,
                            gps_vel_noise_m_s: float = 0.05, accel_noise_m_s2: float = 0.05,
                            imu_hz: float | None = None, g: float = 9.80665):
    """Flight-path reconstruction (data compatibility): position and velocity from the accelerometers and the
    attitude, corrected by the GPS fixes, with a Kalman filter and a Rauch-Tung-Striebel smoother per NED axis
    (state: position, velocity, accelerometer bias).

    ``df`` is a uniform flight table with time, phi, theta, psi, ax, ay, az (specific force, m/s^2),
    pos_n/e/d (m) and vel_n/e/d (m/s), the GPS channels already shifted by their latency
    (:func:`heliid.ident.verify.flight_table`). The inertial acceleration is ``R_nb f + g e_d`` (eq. 2).
    ``gps_times`` are the instants (s, latency-corrected) of the GPS fixes. Without them every row counts as
    a fix, its noise variance scaled by the oversampling (table rate / ``gps_hz``) when the GPS rate is known:
    an approximation of the same information.
    Noise figures are 1-sigma per sample; ``imu_hz`` is the accelerometer's sample rate (default: the table's).
    Returns a copy of ``df`` with pos_n/e/d, vel_n/e/d, height and the body velocities u, v, w replaced.

    GPS noise (5 cm, 5 cm/s at 10 Hz) taken at face value puts centimetres of height and centimetres per
    second of vertical speed into every window's initial state; near the ground the ground-effect factor is
    steep in height and thrust steep in vertical speed, and the grey box's ge_scale came out 3 % low, 3.3 CR.
    """
    t = np.asarray(df["time"], float)
    dt = float(np.median(np.diff(t)))
    R_nb = _euler_to_rnb(*(np.asarray(df[c], float) for c in ("phi", "theta", "psi")))
    f_b = np.asarray(df[["ax", "ay", "az"]], float)
    a_ned = np.einsum("nij,nj->ni", R_nb, f_b)
    a_ned[:, 2] += g
    pos = np.asarray(df[["pos_n", "pos_e", "pos_d"]], float)
    vel = np.asarray(df[["vel_n", "vel_e", "vel_d"]], float)
    scale = 1.0
    if gps_times is not None:
        gt = np.asarray(gps_times, float)
        gt = gt[(gt >= t[0] - 0.5 * dt) & (gt <= t[-1] + 0.5 * dt)]
        idx = np.unique(np.clip(np.round((gt - t[0]) / dt).astype(np.int64), 0, len(t) - 1))
    else:
        idx = np.arange(len(t), dtype=np.int64)
        if gps_hz:  # interpolated fixes: about (table rate / GPS rate) rows per independent fix
            scale = max(1.0, 1.0 / (dt * gps_hz))
    if len(idx) < 2:
        raise IdentificationError("flight-path reconstruction needs at least two GPS fixes")
    q_acc = accel_noise_m_s2 ** 2 / (imu_hz or 1.0 / dt)  # spectral density of white noise sampled at imu_hz
    q_bias = (1e-3) ** 2  # bias random walk, (m/s^2)^2/s: constant over a flight in practice
    out = df.copy()
    xs = np.zeros((len(t), 3, 3))
    for a in range(3):
        meas = np.column_stack([pos[idx, a], vel[idx, a]])
        xs[:, a] = _kinematic_rts(a_ned[:, a], idx, meas, dt, q_acc, q_bias, scale * gps_pos_noise_m ** 2,
                                  scale * gps_vel_noise_m_s ** 2, 0.1 ** 2)
    for a, c in enumerate(("pos_n", "pos_e", "pos_d")):
        out[c] = xs[:, a, 0]
    for a, c in enumerate(("vel_n", "vel_e", "vel_d")):
        out[c] = xs[:, a, 1]
    if "height" in out:
        out["height"] = -xs[:, 2, 0]
    v_b = np.einsum("nji,nj->ni", R_nb, xs[:, :, 1])  # R_nb' v_ned
    for a, c in enumerate(("u", "v", "w")):
        out[c] = v_b[:, a]
    return out


FLIGHT_PATH_CHANNELS = ("phi", "theta", "psi", "ax", "ay", "az", "pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d")


def flight_path_table(flight: Any, df=None):
    """``flight_table(flight, rate_hz=None)`` (or ``df``) with position and velocity from
    :func:`reconstruct_flight_path`, the GPS fix instants and noise figures taken from the flight where it
    records them (its raw ``gps`` table, ``meta["sensors"]``), else the paper's RTK accuracy (5 cm, 5 cm/s).
    Returns ``(table, note)``; the table is unchanged (and the note says why) when a channel is missing."""
    from heliid.ident.verify import sensor_latencies

    df = flight_table(flight, rate_hz=None) if df is None else df
    missing = [c for c in FLIGHT_PATH_CHANNELS if c not in df]
    if missing:
        return df, f"no flight-path reconstruction (no {', '.join(missing)}): GPS states as logged"
    sens = (getattr(flight, "meta", None) or {}).get("sensors") or {}
    kw = {k: float(sens[k]) for k in ("gps_pos_noise_m", "gps_vel_noise_m_s", "accel_noise_m_s2", "imu_hz", "gps_hz")
          if isinstance(sens.get(k), (int, float)) and sens[k] > 0}
    gps = (getattr(flight, "tables", None) or {}).get("gps")
    if gps is not None and "time" in gps:
        kw["gps_times"] = np.asarray(gps["time"], float) - sensor_latencies(flight)["gps"]
    return reconstruct_flight_path(df, **kw), None


@dataclass
class GreyBoxResult:
    """Estimated physical parameters with Cramer-Rao bounds (absolute, in each parameter's unit)."""

    names: list[str]
    values: np.ndarray
    start: np.ndarray
    cov: np.ndarray
    R: np.ndarray
    outputs: list[str]
    iterations: int
    converged: bool
    history: list[float]
    elapsed_s: float
    n_windows: int
    params: Any = None                  # HelicopterParams at the estimate
    notes: list[str] = field(default_factory=list)
    cr_method: str = "window"           # which covariance ``cov`` is (see GreyBox's cr_method)
    covariances: dict[str, np.ndarray] = field(default_factory=dict)  # every one computed, same units as cov

    def cr_by(self, method: str) -> np.ndarray:
        """CR bounds from one of ``covariances`` ("fisher", "morelli", "window")."""
        return np.sqrt(np.maximum(np.diag(self.covariances[method]), 0.0))

    @property
    def cr(self) -> np.ndarray:
        return np.sqrt(np.maximum(np.diag(self.cov), 0.0))

    @property
    def cr_percent(self) -> np.ndarray:
        return 100.0 * self.cr / np.abs(self.values)

    @property
    def correlation(self) -> np.ndarray:
        s = self.cr
        return self.cov / np.outer(s, s)

    def table(self) -> list[dict[str, Any]]:
        return [{"name": n, "value": float(v), "start": float(s), "cr": float(c), "cr_percent": float(cp)}
                for n, v, s, c, cp in zip(self.names, self.values, self.start, self.cr, self.cr_percent)]


# ------------------------------------------------------------------------------------------ estimator
class GreyBox:
    """Grey-box output error of HelicopterParams fields from flights (see module docstring).

    Parameters
    ----------
    params0 : HelicopterParams to start from (the other fields are held).
    names : the fields to estimate (default k_beta, lock_number, k_lat, k_lon, ge_scale).
    outputs : measured channels compared (default phi, theta, p, q, r, az).
    window_s, settle_s : window length and the start of each window left out of the cost (s).
    max_iter, tol : iteration limit; stop when the relative cost decrease is below tol.
    fd_rel : relative forward-difference step of the parameters.
    sim_dt : integration step (s) of the simulator; default the largest step <= 2.5 ms that divides the
        command interval (RK4 at 2.5 ms reproduces 1 ms flights here to ~1e-7 in the estimates).
    rate_hz : rate of the compared outputs.
    smooth_s : Savitzky-Golay window (s) for the measured initial states and the accelerations.
    colored_lags_s : lag span (s) of Morelli's per-output coloured-residual correction (0: not computed).
    cr_method : which covariance gives ``cov`` and the CR bounds: "window" (default; sandwich over the
        windows' scores, for residuals correlated within a window and across outputs), "morelli", or "fisher"
        (plain inverse information). All that could be computed are in ``GreyBoxResult.covariances``.
    ground_margin_m : windows in which the CG comes closer than skid_height + this to the ground (skid
        contact, before lift-off and after touch-down) are left out.
    flight_path : take the windows' initial position and velocity from :func:`reconstruct_flight_path`
        (accelerometers and attitude fused with the GPS fixes) instead of the GPS channels smoothed over
        ``smooth_s`` (which leaves the GPS noise of a single fix in them).
    """

    def __init__(self, params0: Any, names: Sequence[str] = DEFAULT_GREYBOX_PARAMS,
                 outputs: Sequence[str] = DEFAULT_OUTPUTS, window_s: float = 2.0, settle_s: float = 0.1,
                 max_iter: int = 10, tol: float = 1e-4, fd_rel: float = 1e-3, sim_dt: float | None = None,
                 rate_hz: float = 100.0, smooth_s: float = 0.1, colored_lags_s: float = 0.5,
                 ground_margin_m: float = 0.03, flight_path: bool = True, cr_method: str = "window",
                 progress: Callable[[float], None] | None = None):
        fields = params0.to_dict()
        bad = [n for n in names if n not in fields or not isinstance(fields[n], (int, float))]
        if bad:
            raise IdentificationError(f"not a numeric helicopter parameter: {', '.join(bad)}")
        zero = [n for n in names if fields[n] == 0]
        if zero:
            raise IdentificationError(f"parameter(s) {', '.join(zero)} start at 0: give a non-zero start value")
        self.params0, self.names, self.outputs = params0, list(names), list(outputs)
        self.window_s, self.settle_s = window_s, settle_s
        self.max_iter, self.tol, self.fd_rel, self.sim_dt = max_iter, tol, fd_rel, sim_dt
        self.rate_hz = rate_hz
        self.smooth_s = smooth_s
        self.colored_lags_s = colored_lags_s
        self.ground_margin_m = ground_margin_m
        self.flight_path = flight_path
        if cr_method not in ("window", "morelli", "fisher"):
            raise IdentificationError(f"cr_method must be 'window', 'morelli' or 'fisher', got {cr_method!r}")
        self.cr_method = cr_method
        self._notes: list[str] = []
        self._contacts: set[int] = set()
        self.progress = progress

    # ------------------------------------------------------------ data
    def _windows(self, flights, segments):
        wins = []
        for fi, f in enumerate(flights):
            df = flight_table(f, rate_hz=None)
            if self.flight_path:
                df, note = flight_path_table(f, df)
                if note:
                    self._notes.append(f"flight {fi}: {note}")
            need = ["time", "pos_n", "pos_e", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r", *INPUTS,
                    *self.outputs]
            if "pos_d" not in df and "height" in df:
                df = df.assign(pos_d=-df["height"])
            missing = [c for c in need + ["pos_d"] if c not in df]
            if missing:
                raise IdentificationError(f"flight {fi} lacks channel(s) {', '.join(sorted(set(missing)))}")
            t = np.asarray(df["time"], float)
            dt = float(np.median(np.diff(t)))
            cmd = np.asarray(df[list(INPUTS)], float)
            p0 = self.params0
            servo = _servo_states(cmd, dt, p0.servo_wn, p0.servo_zeta, int(getattr(p0, "servo_order", 2)))
            state_cols = ["pos_n", "pos_e", "pos_d", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"]
            # the window's initial state from smoothed measurements (the noise of one raw sample would enter
            # every prediction of the window as an error in its initial condition)
            xs, xds = smooth_derivative(np.asarray(df[state_cols], float), dt, self.smooth_s)
            rates_dot = xds[:, 9:12]
            wind = np.asarray(df[["wind_n", "wind_e", "wind_d"]], float) if "wind_n" in df else None
            spans = segments[fi] if segments is not None else [(t[0], t[-1])]
            n_w = max(int(round(self.window_s / dt)), 4)
            for a, b in spans:
                i0 = int(np.searchsorted(t, a))
                i1 = int(np.searchsorted(t, b))
                height = -np.asarray(df["pos_d"], float)
                for s in range(i0, i1 - n_w + 1, n_w):
                    e = s + n_w
                    if np.min(height[s:e]) < p0.skid_height + self.ground_margin_m:
                        continue  # skid contact: ground reactions are not what is identified here
                    x = np.zeros(23)
                    x[:12] = xs[s]
                    x[15:19] = servo[s, :, 0]
                    x[19:23] = servo[s, :, 1]
                    wins.append({"flight": fi, "t": t[s:e] - t[s], "dt": dt, "x": x, "cmd": cmd[s:e],
                                 "rates_dot": rates_dot[s], "wind": None if wind is None else wind[s:e],
                                 "y": np.asarray(df[self.outputs].iloc[s:e], float)})
        if not wins:
            raise IdentificationError(f"no window of {self.window_s} s fits in the given flights/segments")
        return wins

    # ------------------------------------------------------------ model
    def _params_at(self, theta):
        vals = {n: float(getattr(self.params0, n)) * (1.0 + th) for n, th in zip(self.names, theta)}
        return self.params0.replace(**vals)

    def _setups(self, params, wins):
        """One heliid.sim FlightSetup per window (run_setups: no per-flight table building)."""
        from heliid.model import rhs
        from heliid.sim import FlightSetup, SensorConfig, actuator_limits

        pvec = params.to_vector()
        u_min, u_max = actuator_limits(params)
        sensors = SensorConfig(noise=False, truth_hz=self.rate_hz, imu_hz=self.rate_hz, attitude_hz=self.rate_hz)
        out = []
        for w in wins:
            sim_dt = self.sim_dt or w["dt"] / math.ceil(w["dt"] / 2.5e-3 - 1e-9)
            wind0 = np.zeros(3) if w["wind"] is None else w["wind"][0]
            x0 = _hidden_states(w["x"], w["cmd"][0], wind0, pvec, w["rates_dot"], params)
            ctrl = PlaybackController(w["cmd"], w["dt"])
            out.append(FlightSetup(
                rhs=rhs, pvec=pvec, x0=x0, g=params.g, skid_height=params.skid_height, controller=ctrl,
                controller_state=ctrl.initial_state(None), controller_params=ctrl.params_vector(),
                duration_s=float(w["t"][-1] + w["dt"]), dt=sim_dt,
                wind=np.zeros((1, 3)) if w["wind"] is None else np.ascontiguousarray(w["wind"]),
                wind_dt=w["dt"], sensors=sensors, u_min=u_min, u_max=u_max))
        return out

    def _predict_many(self, theta_list, wins):
        from heliid.model import STATE_NAMES
        from heliid.sim import run_setups
        from heliid.sim.result import TRUTH_EXTRA

        cols = ["time", *STATE_NAMES, *TRUTH_EXTRA]
        try:
            idx = [cols.index(o) for o in self.outputs]
        except ValueError:
            raise IdentificationError(f"outputs must be simulator truth channels ({', '.join(cols[1:])})") from None
        setups = []
        for th in theta_list:
            setups += self._setups(self._params_at(th), wins)
        res = run_setups(setups)
        p0 = self.params0
        i_d, i_phi, i_th = cols.index("pos_d"), cols.index("phi"), cols.index("theta")
        out = []
        for j in range(len(theta_list)):
            preds = []
            for i, w in enumerate(wins):
                r = res[j * len(wins) + i]
                tr = r.truth
                yh = np.column_stack([np.interp(w["t"], tr[:, 0], tr[:, k]) for k in idx])
                if r.failure is not None:
                    yh[w["t"] >= r.failure["time"]] = np.nan
                # a simulated skid contact (the model's four contact points, as in heliid.model) ends the
                # usable part of the window: the ground reaction is stiff, and finite-difference sensitivities
                # across it are meaningless (one such window near lift-off outweighed all the others 5e4 to 1)
                sf, cf = np.sin(tr[:, i_phi]), np.cos(tr[:, i_phi])
                st, ct = np.sin(tr[:, i_th]), np.cos(tr[:, i_th])
                depth = (tr[:, i_d] + np.abs(st) * p0.skid_x + np.abs(sf * ct) * abs(p0.skid_y)
                         + cf * ct * p0.skid_height)
                hit = np.flatnonzero(depth > 0.0)
                if len(hit):
                    yh[w["t"] >= tr[hit[0], 0] - w["dt"]] = np.nan
                    self._contacts.add(i)
                preds.append(yh)
            out.append(preds)
        return out

    # ------------------------------------------------------------ fit
    def fit(self, flights: Sequence[Any], segments: Sequence[Sequence[tuple[float, float]]] | None = None
            ) -> GreyBoxResult:
        """Estimate from flights (Flight or uniform DataFrame); segments: per flight [(t_start, t_end), ...]."""
        t_begin = time.perf_counter()
        self._notes, self._contacts = [], set()
        wins = self._windows(list(flights), segments)
        keep = [w["t"] >= self.settle_s for w in wins]
        y = np.vstack([w["y"][k] for w, k in zip(wins, keep)])
        y[:, [i for i, o in enumerate(self.outputs) if o == "psi"]] = np.unwrap(
            y[:, [i for i, o in enumerate(self.outputs) if o == "psi"]], axis=0)

        def stack(preds):
            return np.vstack([p[k] for p, k in zip(preds, keep)])

        npar = len(self.names)

        def debias(res, ok):
            """Output biases (sensor offsets, IMU bias) projected out: residual minus its mean per output."""
            return res - np.mean(res[ok], axis=0)

        def evaluate(theta, with_sens):
            thetas = [theta] + ([theta + self.fd_rel * np.eye(npar)[j] for j in range(npar)] if with_sens else [])
            preds = self._predict_many(thetas, wins)
            yhat = stack(preds[0])
            ok = np.all(np.isfinite(yhat), axis=1)
            S = [(stack(p) - yhat) / self.fd_rel for p in preds[1:]]
            for sk in S:
                ok &= np.all(np.isfinite(sk), axis=1)
            v = debias(y - yhat, ok)
            S = [debias(sk, ok) for sk in S]
            return v, S, ok

        theta = np.zeros(npar)
        v, S, ok = evaluate(theta, True)
        R = np.maximum(np.mean(v[ok] ** 2, axis=0), 1e-12)
        history, lam, converged, it = [], 1e-3, False, 0
        for it in range(1, self.max_iter + 1):
            sw = 1.0 / np.sqrt(R)
            r = (v[ok] * sw).ravel()
            J = np.column_stack([(sk[ok] * sw).ravel() for sk in S])
            cost = 0.5 * float(r @ r)
            history.append(cost)
            H, g = J.T @ J, J.T @ r
            accepted = False
            for _ in range(6):
                step = np.linalg.solve(H + lam * np.diag(np.diag(H)) + 1e-12 * np.eye(npar), g)
                # limited to 20 % per iteration: the sensitivities are local
                step = step * min(1.0, 0.2 / max(np.max(np.abs(step)), 1e-300))
                v_new, S_new, ok_new = evaluate(theta + step, True)
                both = ok & ok_new
                if 0.5 * float(np.sum(v_new[both] ** 2 / R)) < 0.5 * float(np.sum(v[both] ** 2 / R)):
                    accepted = True
                    break
                lam *= 10
            if not accepted:
                converged = True  # no descent direction: at the minimum to finite-difference precision
                break
            rel_step = float(np.max(np.abs(step)))
            theta, v, S, ok = theta + step, v_new, S_new, ok_new
            lam = max(lam / 10, 1e-6)
            R = np.maximum(np.mean(v[ok] ** 2, axis=0), 1e-12)
            if self.progress:
                self.progress(it / self.max_iter)
            # converged when the step is small against the parameters' own CR bounds
            cr_rel = np.sqrt(np.maximum(np.diag(np.linalg.pinv(H)), 0.0))
            if np.all(np.abs(step) < 0.1 * np.maximum(cr_rel, 1e-6)) or rel_step < 1e-4:
                converged = True
                break
        sw = 1.0 / np.sqrt(R)
        J = np.column_stack([(sk[ok] * sw).ravel() for sk in S])
        history.append(0.5 * float(np.sum(v[ok] ** 2 / R)))
        Minv = np.linalg.pinv(J.T @ J)
        covs = {"fisher": Minv}
        if self.colored_lags_s > 0:
            # Morelli's coloured-residual correction, per output: M^-1 [sum_k r(k) S_(i)' S_(i+k)] M^-1, lags up
            # to colored_lags_s at the data's own rate
            lags = int(round(self.colored_lags_s / wins[0]["dt"]))
            Sc = np.zeros((npar, npar))
            for o in range(len(self.outputs)):
                Jo = np.column_stack([sk[ok, o] * sw[o] for sk in S])
                vo = v[ok, o] * sw[o]
                n = len(vo)
                for k in range(0, min(lags, n - 1) + 1):
                    rk = float(vo[: n - k] @ vo[k:]) / n
                    Ck = Jo[: n - k].T @ Jo[k:]
                    Sc += rk * (Ck if k == 0 else Ck + Ck.T)
            covs["morelli"] = Minv @ Sc @ Minv
        # Window-cluster (sandwich) bounds: M^-1 [sum_w g_w g_w'] M^-1 G/(G-1), g_w the score of window w
        # (sum over its samples and outputs of S' R^-1 v). Each window is its own simulation from its own
        # measured initial state, so its residuals are correlated over the whole window and across outputs
        # (an initial-state error shows in phi and p, theta and q, az at once), and windows are close to
        # independent of each other. The per-output Morelli correction sees neither the cross-output part nor
        # lags beyond colored_lags_s; on the benchmark's flights it left the truth 2-5 bounds away.
        wid = np.concatenate([np.full(int(k.sum()), i) for i, k in enumerate(keep)])[ok]
        Jw = np.stack([sk[ok] * sw for sk in S], axis=-1)        # (n, outputs, npar)
        g_all = np.einsum("nop,no->np", Jw, v[ok] * sw)           # per-sample score
        G = np.zeros((len(wins), npar))
        np.add.at(G, wid, g_all)
        G = G[np.any(G != 0, axis=1)]
        n_g = len(G)
        if n_g > npar:
            covs["window"] = Minv @ (G.T @ G) @ Minv * (n_g / (n_g - 1))
        for k_ in covs:
            covs[k_] = 0.5 * (covs[k_] + covs[k_].T)
        method = self.cr_method if self.cr_method in covs else ("morelli" if "morelli" in covs else "fisher")
        cov_rel = covs[method]
        start = np.array([float(getattr(self.params0, n)) for n in self.names])
        values = start * (1.0 + theta)
        cov = cov_rel * np.outer(start, start)
        notes = list(self._notes)
        if method != self.cr_method:
            notes.append(f"CR bounds by {method!r}: {self.cr_method!r} needs more windows than parameters")
        if not ok.all():
            notes.append(f"{int((~ok).sum())} samples left out (a window's simulation failed, diverged or touched "
                         "the ground)")
        if self._contacts:
            notes.append(f"{len(self._contacts)} window(s) simulated into skid contact at some iterate: the samples "
                         "from the contact on were left out of that evaluation")
        return GreyBoxResult(self.names, values, start, cov, R, self.outputs, it, converged, history,
                             time.perf_counter() - t_begin, len(wins), self._params_at(theta), notes, method,
                             {k_: c * np.outer(start, start) for k_, c in covs.items()})
