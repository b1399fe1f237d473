"""BaselineStabilizer: LQR with integral action on the linearized full model at hover trim, plus position hold.

Design (all in :meth:`BaselineStabilizer.__init__`, from :func:`heliid.model.linearize` at the hover trim):

- The 23-state linear model is split into the measured states x_m = [pos_n, pos_e, pos_d, u, v, w,
  phi, theta, psi, p, q, r] (reconstructed from the sensors: NED position and velocity from the onboard
  navigation filter of :mod:`heliid.sim.navigation` (GPS fused with the accelerometers; the default), or
  with ``navigation_filter=False`` from the raw GPS; the velocity rotated into body axes with the measured
  attitude; attitude; gyro) and the unmeasured ones x_u (flapping a_s, b_s, the gyro integrator yaw_int,
  the servo positions and rates).
- x_u is reproduced inside the controller by the model's own sub-block, x_u' = A_uu x_u + A_um x_m +
  B_u du, discretized exactly (ZOH) at the controller rate: a reduced-order open-loop observer, stable
  because those modes are (the gyro integrator copy gets a 20 s leak so gyro bias cannot make it drift).
- Integral action on the position error (in the heading frame), the height error and the heading error.
- Continuous LQR (Bryson weights, below) on the augmented 27-state model: du = -K [dx; z].
- Position and velocity errors are rotated into the current heading frame, so the gain designed at
  psi = 0 holds at any heading (hover dynamics do not depend on heading).
- History: until 2026-12-12 the default fed the raw 10 Hz GPS back (``navigation_filter=False``, still
  available). Its height loop turned the GPS noise and sample-and-hold into a 1.6 Hz heave shake, az 3.35
  m/s^2 and w 0.30 m/s rms in a still-air 5 m hover (0.52 and 0.056 on the filter), which biased every
  simulated identification flight (docs/simulator.md).
- The manoeuvre's excitation is added by the simulator after this controller, so it is not fought by
  the servo-state feedback; the stabilizer only sees its effect on the measured motion.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.linalg import expm, solve_continuous_are

from heliid.errors import SynthesisError
from heliid.sim.controller import STEP_SIGNATURE, Controller
from heliid.sim.navigation import DEFAULT_NAVIGATION, NAV_GAIN_SIZE, NAV_STATE_SIZE, navigation_gains, navigation_update

MEASURED = ("pos_n", "pos_e", "pos_d", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r")
N_X, N_M, N_U, N_Z = 23, 12, 11, 4
# parameter vector layout
O_XT = 0                      # trim state (23)
O_UT = O_XT + N_X             # trim input (4)
O_K = O_UT + 4                # gain (4 x 27), row-major
O_AD = O_K + 4 * (N_X + N_Z)  # observer Ad (11 x 11)
O_BD = O_AD + N_U * N_U       # observer Bd (11 x 16): [x_m (12), du (4)]
O_H = O_BD + N_U * (N_M + 4)  # controller period (s)
O_ZMAX = O_H + 1              # integrator clamps (4)
O_SKID = O_ZMAX + N_Z         # skid height (m): reference at or below it = on the ground
O_GCOL = O_SKID + 1           # collective reduction on the ground (rad) and its time constant (s)
O_NAV = O_GCOL + 2            # navigation filter: gravity (m/s^2), its Kalman gains (NAV_GAIN_SIZE), on / off
O_NAV_ON = O_NAV + 1 + NAV_GAIN_SIZE  # 1.0: fly the navigation filter, 0.0: raw GPS
N_PARAMS = O_NAV_ON + 1
# controller state: [integrators (4), ground collective reduction (1), observer of x_u (11), navigation filter
# (NAV_STATE_SIZE)], then the step's scratch (error vector dx (27), du (4), next observer state (11)): no
# allocation per controller tick
S_GCOL = N_Z
S_XU = N_Z + 1
S_NAV = S_XU + N_U
S_DX = S_NAV + NAV_STATE_SIZE
NAV_STATE_NAMES = ("nav_pos_n", "nav_pos_e", "nav_pos_d", "nav_vel_n", "nav_vel_e", "nav_vel_d",
                   *(f"nav_gps_last_{j}" for j in range(6)), "nav_started")
S_DU = S_DX + N_X + N_Z
S_XN = S_DU + 4
N_STATE_TOTAL = S_XN + N_U

#: Bryson's-rule sizes: the deviation that costs as much as one unit (state order of STATE_NAMES)
DEFAULT_STATE_SIZE = {"pos_n": 0.3, "pos_e": 0.3, "pos_d": 0.2, "u": 0.5, "v": 0.5, "w": 0.5,
                      "phi": 0.1, "theta": 0.1, "psi": 0.1, "p": 0.5, "q": 0.5, "r": 0.5}
DEFAULT_INTEGRAL_SIZE = (1.0, 1.0, 0.5, 0.5)  # m s, m s, m s, rad s
DEFAULT_INPUT_SIZE = (0.03, 0.03, 0.1, 0.01)  # rad of servo input


# _nrt=False: no reference counting of the array arguments at every tick (atomic instructions; the batch's
# flights share their stacked arrays' counts across threads); the step allocates nothing
@njit(STEP_SIGNATURE, cache=True, _nrt=False)
def lqr_step(t, meas, ref, state, prm, u_out):  # pragma: no cover - compiled
    if state.shape[0] < N_STATE_TOTAL:
        raise ValueError("lqr_step: controller state too short (use BaselineStabilizer.initial_state)")
    nxz = N_X + N_Z
    psi = meas[8]
    c, s = math.cos(psi), math.sin(psi)
    h = prm[O_H]
    if prm[O_NAV_ON] != 0.0:
        # position and velocity from the navigation filter, not the raw 10 Hz GPS (heliid.sim.navigation)
        navigation_update(meas, state, S_NAV, prm, O_NAV + 1, h, prm[O_NAV])
        nv = S_NAV
        en, ee, ed = state[nv] - ref[0], state[nv + 1] - ref[1], state[nv + 2] - ref[2]
        dvn, dve, dvd = state[nv + 3] - ref[3], state[nv + 4] - ref[4], state[nv + 5] - ref[5]
    else:  # raw GPS (navigation_filter=False; the default until 2026-12-12: module docstring)
        en, ee, ed = meas[0] - ref[0], meas[1] - ref[1], meas[2] - ref[2]
        dvn, dve, dvd = meas[3] - ref[3], meas[4] - ref[4], meas[5] - ref[5]
    phi, th = meas[6], meas[7]
    cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th)
    dx = S_DX  # dx[j] is state[dx + j]
    state[dx + 0] = c * en + s * ee  # position error in the heading frame
    state[dx + 1] = -s * en + c * ee
    state[dx + 2] = ed
    # velocity error in body axes: R_nb^T [dvn, dve, dvd] (eq. 1-2)
    state[dx + 3] = ct * c * dvn + ct * s * dve - st * dvd
    state[dx + 4] = (sf * st * c - cf * s) * dvn + (sf * st * s + cf * c) * dve + sf * ct * dvd
    state[dx + 5] = (cf * st * c + sf * s) * dvn + (cf * st * s - sf * c) * dve + cf * ct * dvd
    state[dx + 6] = phi - prm[O_XT + 6]
    state[dx + 7] = th - prm[O_XT + 7]
    dpsi = psi - ref[9]
    state[dx + 8] = (dpsi + math.pi) % (2.0 * math.pi) - math.pi
    for j in range(3):
        state[dx + 9 + j] = meas[9 + j] - prm[O_XT + 9 + j]
    for j in range(N_U):
        state[dx + N_M + j] = state[S_XU + j]
    for j in range(N_Z):
        state[dx + N_X + j] = state[j]
    # on the ground (reference at or below the skid height): collective eased down by O_GCOL, so the
    # helicopter stays on the skids before take-off and settles after landing; integrators frozen
    on_ground = -ref[2] <= prm[O_SKID] + 0.005
    target = prm[O_GCOL] if on_ground else 0.0
    state[S_GCOL] += (target - state[S_GCOL]) * min(h / prm[O_GCOL + 1], 1.0)
    for i in range(4):
        acc = 0.0
        for j in range(nxz):
            acc += prm[O_K + i * nxz + j] * state[dx + j]
        state[S_DU + i] = -acc
    state[S_DU + 3] -= state[S_GCOL]
    for i in range(4):
        u_out[i] = prm[O_UT + i] + state[S_DU + i]
    # integrators (Euler at the controller period), clamped; bled off on the ground (standing on the
    # skids, position and height errors cannot be corrected)
    zin = (state[dx + 0], state[dx + 1], state[dx + 2], state[dx + 8])
    for j in range(N_Z):
        if on_ground:
            z = state[j] * (1.0 - h / 0.5)
        else:
            z = state[j] + h * zin[j]
        zmax = prm[O_ZMAX + j]
        state[j] = min(max(z, -zmax), zmax)
    # reduced-order observer of the unmeasured states
    nb = N_M + 4
    for i in range(N_U):
        acc = 0.0
        for j in range(N_U):
            acc += prm[O_AD + i * N_U + j] * state[S_XU + j]
        for j in range(N_M):
            acc += prm[O_BD + i * nb + j] * state[dx + j]
        for j in range(4):
            acc += prm[O_BD + i * nb + N_M + j] * state[S_DU + j]
        state[S_XN + i] = acc
    for i in range(N_U):
        state[S_XU + i] = state[S_XN + i]


class BaselineStabilizer(Controller):
    """LQR + integral position/height/heading hold, designed on ``linearize(params, trim_point)``.

    Parameters
    ----------
    params, trim_point : the helicopter and the hover trim to design at (psi is taken as 0).
    rate_hz : controller rate (the simulator holds the output between calls).
    state_size, integral_size, input_size : Bryson weights (see module constants).
    ground_collective_drop : collective reduction (rad of servo input) eased in with a 1 s time constant
        while the reference is on the ground (take-off wait, after landing).
    navigation_filter : fly on the navigation filter (True, the default) or feed the raw GPS back (False:
        the former default, whose height loop shakes at 1.6 Hz on the GPS noise; module docstring, "History").
    navigation : design figures of the navigation filter (keys of ``heliid.sim.navigation.DEFAULT_NAVIGATION``).
    """

    step_fn = lqr_step

    def __init__(self, params, trim_point=None, rate_hz: float = 200.0, state_size: dict | None = None,
                 integral_size=DEFAULT_INTEGRAL_SIZE, input_size=DEFAULT_INPUT_SIZE,
                 ground_collective_drop: float = 0.01, navigation_filter: bool = True,
                 navigation: dict | None = None):
        from heliid.model import STATE_NAMES, trim
        from heliid.model.linearize import linearize

        self.name = "baseline_lqr"
        self.rate_hz = float(rate_hz)
        if trim_point is None:
            trim_point = trim(params, height=5.0)
        self.trim = trim_point
        lin = linearize(params, trim_point)
        names = list(lin.states)
        if names != list(STATE_NAMES):
            raise SynthesisError("linear model states are not in STATE_NAMES order", where="BaselineStabilizer")
        A, B = lin.A, lin.B
        im = [names.index(n) for n in MEASURED]
        iu = [i for i in range(N_X) if i not in im]
        if im != list(range(N_M)):
            raise SynthesisError("measured states must be the first 12 of STATE_NAMES", where="BaselineStabilizer")
        # augmented model with integrators of [pos_n, pos_e, pos_d, psi] errors
        Ci = np.zeros((N_Z, N_X))
        for j, n in enumerate(("pos_n", "pos_e", "pos_d", "psi")):
            Ci[j, names.index(n)] = 1.0
        Aa = np.block([[A, np.zeros((N_X, N_Z))], [Ci, np.zeros((N_Z, N_Z))]])
        Ba = np.vstack([B, np.zeros((N_Z, 4))])
        size = {**DEFAULT_STATE_SIZE, **(state_size or {})}
        q = np.zeros(N_X + N_Z)
        for n, v in size.items():
            q[names.index(n)] = 1.0 / v**2
        q[N_X:] = 1.0 / np.asarray(integral_size, dtype=float) ** 2
        # tiny weight on the unmeasured states keeps the Riccati problem well posed
        q[iu] = 1e-6
        Q = np.diag(q)
        R = np.diag(1.0 / np.asarray(input_size, dtype=float) ** 2)
        try:
            P = solve_continuous_are(Aa, Ba, Q, R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise SynthesisError(f"LQR Riccati equation has no stabilizing solution ({exc})",
                                 where="BaselineStabilizer") from None
        K = np.linalg.solve(R, Ba.T @ P)
        cl = np.linalg.eigvals(Aa - Ba @ K)
        if not np.all(cl.real < 0):
            raise SynthesisError("LQR closed loop is not stable", where="BaselineStabilizer")
        # observer of the unmeasured states, exact ZOH discretization at the controller period
        h = 1.0 / self.rate_hz
        Auu = A[np.ix_(iu, iu)].copy()
        yi = iu.index(names.index("yaw_int"))
        Auu[yi, yi] -= 1.0 / 20.0  # leak on the gyro-integrator copy
        Bu = np.hstack([A[np.ix_(iu, im)], B[iu, :]])
        M = np.zeros((N_U + Bu.shape[1], N_U + Bu.shape[1]))
        M[:N_U, :N_U] = Auu
        M[:N_U, N_U:] = Bu
        E = expm(M * h)
        Ad, Bd = E[:N_U, :N_U], E[:N_U, N_U:]
        prm = np.zeros(N_PARAMS)
        prm[O_XT:O_XT + N_X] = trim_point.x
        prm[O_UT:O_UT + 4] = trim_point.u
        prm[O_K:O_AD] = K.ravel()
        prm[O_AD:O_BD] = Ad.ravel()
        prm[O_BD:O_H] = Bd.ravel()
        prm[O_H] = h
        # clamp each integrator where its feedback alone could move the inputs by ~ their full size
        kz = np.abs(K[:, N_X:]).max(axis=0)
        prm[O_ZMAX:O_ZMAX + N_Z] = np.where(kz > 0, 0.5 * np.max(input_size) / np.maximum(kz, 1e-12), 1e3)
        prm[O_SKID] = params.skid_height
        prm[O_GCOL] = ground_collective_drop
        prm[O_GCOL + 1] = 1.0
        self.navigation = {**DEFAULT_NAVIGATION, **(navigation or {})}
        prm[O_NAV] = params.g
        prm[O_NAV + 1:O_NAV_ON] = navigation_gains(self.navigation).ravel()
        prm[O_NAV_ON] = 1.0 if navigation_filter else 0.0
        self.navigation_filter = bool(navigation_filter)
        self._ground_drop = ground_collective_drop
        self._params = prm
        self.K = K
        self.closed_loop_poles = cl
        # logged: the integrators and the ground collective reduction (the observer copies are not)
        self.log_channels = ["int_pos_x", "int_pos_y", "int_pos_d", "int_psi", "ground_collective_drop"]
        self.state_names = [*self.log_channels, *[f"{STATE_NAMES[i]}_est" for i in iu], *NAV_STATE_NAMES]

    def initial_state(self, trim) -> np.ndarray:
        return np.zeros(N_STATE_TOTAL)  # the named states, then the step's scratch (see S_DX)

    def params_vector(self) -> np.ndarray:
        return self._params.copy()

    def describe(self) -> dict:
        return {**super().describe(), "design": "LQR + integral action on linearize() at hover trim",
                "hover_height_m": float(-self.trim.x[2]),
                "slowest_closed_loop_pole": float(np.max(self.closed_loop_poles.real)),
                "fastest_closed_loop_pole": float(np.min(self.closed_loop_poles.real)),
                "navigation": {"filter": self.navigation_filter, **self.navigation}}
