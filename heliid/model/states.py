"""Names and index constants of the model's state, input and output vectors (docs/architecture.md)."""

from __future__ import annotations

__all__ = ["STATE_NAMES", "INPUT_NAMES", "OUTPUT_NAMES", "WIND_NAMES", "N_STATES", "N_INPUTS", "N_OUTPUTS"]

STATE_NAMES: tuple[str, ...] = (
    "pos_n", "pos_e", "pos_d",          # NED position of the CG, m (eq. 1); height = -pos_d
    "u", "v", "w",                      # body velocity, m/s (eq. 5)
    "phi", "theta", "psi",              # 3-2-1 Euler angles, rad (eq. 3)
    "p", "q", "r",                      # body rates, rad/s (eq. 5)
    "a_s", "b_s",                       # tip-path-plane flapping, rad (eq. 13): a_s > 0 aft, b_s > 0 right
    "yaw_int",                          # yaw-gyro PI integrator, rad: delta'_ped state of eq. 19 (eq. 17)
    "servo_lat", "servo_lon", "servo_ped", "servo_col",                       # servo positions, rad
    "servo_lat_rate", "servo_lon_rate", "servo_ped_rate", "servo_col_rate",   # servo rates, rad/s
)
INPUT_NAMES: tuple[str, ...] = ("delta_lat", "delta_lon", "delta_ped", "delta_col")
WIND_NAMES: tuple[str, ...] = ("u_wind", "v_wind", "w_wind")   # body-axis wind, the E' inputs (eq. 18)
OUTPUT_NAMES: tuple[str, ...] = (
    "thrust",        # main-rotor thrust T, N (eq. 8)
    "v_induced",     # main-rotor induced velocity at the disc, m/s, positive down (eq. 8, ground effect applied)
    "torque",        # main-rotor shaft torque Q = P / Omega, N m (eqs. 9-10)
    "tail_thrust",   # tail-rotor thrust in the anti-torque direction (-rotor_sense y), N (eq. 12)
    "ax", "ay", "az",  # specific force at the CG in body axes, m/s^2 (what an accelerometer reads)
    "hub_height",    # hub height above ground, m
    "power",         # main-rotor shaft power, W
    "ground_force",  # total skid normal force, N
    "k_ground",      # ground-effect factor on induced velocity/power (1 = out of ground effect)
)
N_STATES, N_INPUTS, N_OUTPUTS = len(STATE_NAMES), len(INPUT_NAMES), len(OUTPUT_NAMES)

X_POS_N, X_POS_E, X_POS_D, X_U, X_V, X_W, X_PHI, X_THETA, X_PSI, X_P, X_Q, X_R = range(12)
X_A_S, X_B_S, X_YAW_INT = 12, 13, 14
X_SERVO_LAT, X_SERVO_LON, X_SERVO_PED, X_SERVO_COL = 15, 16, 17, 18
X_SERVO_LAT_RATE, X_SERVO_LON_RATE, X_SERVO_PED_RATE, X_SERVO_COL_RATE = 19, 20, 21, 22
U_LAT, U_LON, U_PED, U_COL = 0, 1, 2, 3
(Y_THRUST, Y_VI, Y_TORQUE, Y_TAIL_THRUST, Y_AX, Y_AY, Y_AZ, Y_HUB_HEIGHT, Y_POWER, Y_GROUND_FORCE,
 Y_K_GROUND) = range(11)
