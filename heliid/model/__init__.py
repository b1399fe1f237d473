"""The paper's nonlinear helicopter model: parameters, rotations, right-hand side, trim, linearization.

See ``docs/model.md`` (equations to functions, parameters, deviations) and ``docs/architecture.md``.
Index constants for compiled code: ``P_*`` (parameter vector, ``HelicopterParams.to_vector()``), ``X_*``
(state), ``U_*`` (input), ``Y_*`` (``OUTPUT_NAMES``); numba freezes them as compile-time constants.
"""

from heliid.model import params as _params
from heliid.model import states as _states
from heliid.model.dynamics import (
    ground_effect_factor,
    inflow_solve,
    inflow_solve_warm,
    outputs,
    rhs,
    rhs_body_wind,
    rhs_outputs,
    rhs_warm,
)
from heliid.model.linearize import LinearModel, linearize
from heliid.model.params import N_PARAMS, PARAM_NAMES, HelicopterParams, param_sources, param_units
from heliid.model.rotations import euler_rate_matrix, euler_rates, rotation_nb, rotation_nb_into
from heliid.model.states import (
    INPUT_NAMES,
    N_INPUTS,
    N_OUTPUTS,
    N_STATES,
    OUTPUT_NAMES,
    STATE_NAMES,
    WIND_NAMES,
)
from heliid.model.trim import TrimPoint, rest_on_ground, trim

_INDEX = {k: getattr(m, k) for m in (_params, _states) for k in dir(m) if k[:2] in ("P_", "X_", "U_", "Y_")}
globals().update(_INDEX)

__all__ = [
    "HelicopterParams", "PARAM_NAMES", "N_PARAMS", "param_units", "param_sources",
    "trim", "TrimPoint", "rest_on_ground", "linearize", "LinearModel",
    "rhs", "rhs_warm", "rhs_body_wind", "rhs_outputs", "outputs", "inflow_solve", "inflow_solve_warm",
    "ground_effect_factor",
    "rotation_nb", "euler_rate_matrix", "rotation_nb_into", "euler_rates",
    "STATE_NAMES", "INPUT_NAMES", "OUTPUT_NAMES", "WIND_NAMES", "N_STATES", "N_INPUTS", "N_OUTPUTS",
    *sorted(_INDEX),
]
