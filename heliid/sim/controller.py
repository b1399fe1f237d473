"""The controller interface every closed-loop flight uses (stabilizer, LQR/PID baselines, H-infinity).

A controller is a Python object that describes a numba-compiled step function and the float64 arrays
it works on. The simulator calls ``step_fn`` *inside its compiled loop* at ``rate_hz`` and holds the
output between calls (zero-order hold), so a closed-loop flight never returns to Python.

``step_fn(t, meas, ref, state, params, u_out) -> None`` must be an ``@numba.njit`` function (with or
without an explicit signature) taking, in order:

- ``t`` (float64, s): simulation time of this call;
- ``meas`` (float64[16], C-contiguous): the sensors' latest values, :data:`MEAS_CHANNELS`;
- ``ref`` (float64[10]): the manoeuvre's reference trajectory at ``t``, :data:`REF_CHANNELS`;
- ``state`` (float64[n]): the controller's own state, updated in place (integrators, filters...);
- ``params`` (float64[m]): everything the step needs (gains, trim), from :meth:`Controller.params_vector`;
- ``u_out`` (float64[4]): write the absolute actuator commands ``delta_lat, delta_lon, delta_ped,
  delta_col`` (rad) here. The simulator then adds the manoeuvre's excitation and applies the actuator
  limits; what it logs (``actuators`` table) is that final command.

How different controllers share one compiled loop: the loop is compiled once (and cached on disk)
with ``step_fn`` typed as a numba *first-class function* of the signature :data:`STEP_SIGNATURE`.
Passing any njit dispatcher (numba 0.68) converts it to that function type, compiling the controller
for that signature if needed; the loop itself is not recompiled per controller. Arrays must be
float64 and C-contiguous (``np.ascontiguousarray(x, dtype=np.float64)``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

#: measured channels passed to ``step_fn`` (as the sensors report them: noise, latency, rates)
MEAS_CHANNELS: list[str] = [
    "pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d",
    "phi", "theta", "psi", "p", "q", "r", "ax", "ay", "az", "height",
]
#: reference channels passed to ``step_fn`` (NED m, m/s, m/s^2; psi rad)
REF_CHANNELS: list[str] = [
    "pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "acc_n", "acc_e", "acc_d", "psi",
]
#: actuator command order of ``u_out`` (rad, absolute)
INPUT_NAMES: list[str] = ["delta_lat", "delta_lon", "delta_ped", "delta_col"]

_arr = types.float64[::1]
#: numba signature of every controller step function
STEP_SIGNATURE = types.void(types.float64, _arr, _arr, _arr, _arr, _arr)
#: the first-class function type the compiled loop takes for ``step_fn``
STEP_FUNCTION_TYPE = types.FunctionType(STEP_SIGNATURE)


class Controller:
    """Documented base class of simulator controllers (duck typing is enough; subclass for clarity).

    Subclasses set ``name``, ``rate_hz``, ``log_channels`` and ``step_fn`` and implement
    :meth:`initial_state` and :meth:`params_vector`. ``log_channels`` names the first
    ``len(log_channels)`` entries of the controller state; the simulator logs them (``controller``
    table, at ``rate_hz``) together with the reference it was given.
    """

    name: str = "controller"
    rate_hz: float = 200.0
    log_channels: list[str] = []
    step_fn = None

    def initial_state(self, trim) -> np.ndarray:
        """Float64 controller state at the start of a flight (``trim`` is the TrimPoint or None)."""
        return np.zeros(1)

    def params_vector(self) -> np.ndarray:
        """Float64 array with everything ``step_fn`` needs."""
        return np.zeros(1)

    def describe(self) -> dict:
        """A JSON-able description for the flight's metadata."""
        return {"name": self.name, "rate_hz": float(self.rate_hz), "class": type(self).__name__}


@njit(STEP_SIGNATURE, cache=True)
def _constant_step(t, meas, ref, state, params, u_out):
    for i in range(4):
        u_out[i] = params[i]


class OpenLoop(Controller):
    """No feedback: constant actuator commands ``u`` (rad), e.g. the trim, plus the manoeuvre's excitation.

    Use it for open-loop tests (free fall, the bare helicopter's divergence, bare-airframe responses).
    """

    step_fn = _constant_step

    def __init__(self, u=(0.0, 0.0, 0.0, 0.0), rate_hz: float = 200.0):
        self.name = "open_loop"
        self.rate_hz = float(rate_hz)
        self.u = np.ascontiguousarray(u, dtype=np.float64)
        self.log_channels = []

    def initial_state(self, trim) -> np.ndarray:
        return np.zeros(1)

    def params_vector(self) -> np.ndarray:
        return self.u.copy()

    def describe(self) -> dict:
        return {**super().describe(), "u": self.u.tolist()}


def step_function_of(controller):
    """The controller's njit step function (a dispatcher stored on the class comes back as a bound method)."""
    fn = getattr(controller, "step_fn", None)
    fn = getattr(fn, "__func__", fn)
    if fn is None or not hasattr(fn, "py_func"):
        from heliid.errors import ParameterError

        raise ParameterError(
            f"controller {getattr(controller, 'name', controller)!r}: step_fn must be a numba @njit function",
            where="Controller.step_fn",
        )
    return fn
