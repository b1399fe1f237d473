"""The paper's nonlinear helicopter model: parameters, rotations, right-hand side, trim, linearization.

See ``docs/model.md`` (equations to functions, parameters, deviations) and ``docs/architecture.md``.
"""

from heliid.model.dynamics import outputs, rhs, rhs_body_wind, rhs_outputs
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

__all__ = [
    "HelicopterParams", "PARAM_NAMES", "N_PARAMS", "param_units", "param_sources",
    "trim", "TrimPoint", "rest_on_ground", "linearize", "LinearModel",
    "rhs", "rhs_body_wind", "rhs_outputs", "outputs",
    "rotation_nb", "euler_rate_matrix", "rotation_nb_into", "euler_rates",
    "STATE_NAMES", "INPUT_NAMES", "OUTPUT_NAMES", "WIND_NAMES", "N_STATES", "N_INPUTS", "N_OUTPUTS",
]
