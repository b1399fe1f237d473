"""The public API of heliid.model is what docs/architecture.md promises, and its index constants agree."""

import numpy as np
from numba import njit

import heliid.model as M


def test_public_names():
    for name in ("HelicopterParams", "trim", "TrimPoint", "linearize", "LinearModel", "rotation_nb",
                 "euler_rate_matrix", "STATE_NAMES", "INPUT_NAMES", "rhs", "outputs"):
        assert name in M.__all__ and hasattr(M, name)
    assert len(M.STATE_NAMES) == 23 and M.STATE_NAMES[M.X_YAW_INT] == "yaw_int"
    assert M.STATE_NAMES[M.X_SERVO_COL_RATE] == "servo_col_rate" and M.INPUT_NAMES[M.U_COL] == "delta_col"
    assert M.OUTPUT_NAMES[M.Y_AZ] == "az" and M.OUTPUT_NAMES[M.Y_K_GROUND] == "k_ground"
    assert M.PARAM_NAMES[M.P_MASS] == "mass" and M.PARAM_NAMES[M.P_SENSE] == "rotor_sense"


def test_index_constants_usable_in_numba():
    X_W, P_MASS = M.X_W, M.P_MASS

    @njit
    def f(x, pv):
        return x[X_W] * pv[P_MASS]

    x = np.zeros(23)
    x[5] = 2.0
    assert f(x, M.HelicopterParams.paper().to_vector()) == 2.0 * 7.6
