"""Sensor models of the paper's platform (IMU, attitude, RTK GPS, anemometer) and their seeded noise.

Each sensor group samples the true state at its own rate, ``latency_s`` late (the value logged at time
t is the truth at t - latency), and adds white noise plus, for the IMU, a constant bias drawn once per
flight. All noise is drawn up front from a ``numpy.random.Generator`` seeded by the flight's seed, so a
seed reproduces a flight bit for bit. Accuracies default to the paper's (Sec. IV): attitude 0.1 deg,
RTK position 5 cm, velocity 5 cm/s. Noise levels are 1-sigma per sample.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from heliid.errors import ParameterError


@dataclass(frozen=True)
class SensorConfig:
    """Rates (Hz), latencies (s) and 1-sigma noise of the simulated sensors; ``noise=False`` gives perfect sensors."""

    imu_hz: float = 200.0
    imu_latency_s: float = 0.0
    gyro_noise_rad_s: float = 0.005
    gyro_bias_rad_s: float = 0.002  # sigma of the per-flight constant bias
    accel_noise_m_s2: float = 0.05
    accel_bias_m_s2: float = 0.02
    attitude_hz: float = 100.0
    attitude_latency_s: float = 0.005
    attitude_noise_rad: float = math.radians(0.1)
    gps_hz: float = 10.0
    gps_latency_s: float = 0.05
    gps_pos_noise_m: float = 0.05
    gps_vel_noise_m_s: float = 0.05
    anemometer_hz: float = 50.0
    anemometer_latency_s: float = 0.0
    anemometer_noise_m_s: float = 0.1
    truth_hz: float = 100.0
    controller_log_hz: float = 50.0  # controller-table rows (state + reference), capped at the controller rate
    noise: bool = True

    def to_dict(self) -> dict:
        return asdict(self)

    def steps(self, rate_hz: float, dt: float, what: str) -> int:
        """Integration steps per sample of a group at rate_hz; the rate must divide the integration rate."""
        if not rate_hz > 0:
            raise ParameterError(f"{what} must be positive, got {rate_hz}", where="SensorConfig")
        n = round(1.0 / (rate_hz * dt))
        if n < 1 or abs(n * rate_hz * dt - 1.0) > 1e-9:
            raise ParameterError(
                f"{what} = {rate_hz} Hz does not divide the integration rate {1.0 / dt:g} Hz", where="SensorConfig"
            )
        return n

    def latency_steps(self, latency_s: float, dt: float, what: str) -> int:
        if latency_s < 0 or not math.isfinite(latency_s):
            raise ParameterError(f"{what} must be >= 0 s, got {latency_s}", where="SensorConfig")
        return int(round(latency_s / dt))


def draw_noise(cfg: SensorConfig, rng: np.random.Generator, n_imu: int, n_att: int, n_gps: int, n_anem: int):
    """Noise arrays (bias included) for one flight, drawn in a fixed order.

    Returns imu (n, 6: gyro then accelerometer), attitude (n, 3), gps (n, 6: position then velocity), anemometer (n, 3).
    """
    if not cfg.noise:
        return np.zeros((n_imu, 6)), np.zeros((n_att, 3)), np.zeros((n_gps, 6)), np.zeros((n_anem, 3))
    imu_sigma = np.array([cfg.gyro_noise_rad_s] * 3 + [cfg.accel_noise_m_s2] * 3)
    bias_sigma = np.array([cfg.gyro_bias_rad_s] * 3 + [cfg.accel_bias_m_s2] * 3)
    bias = rng.standard_normal(6) * bias_sigma
    imu = rng.standard_normal((n_imu, 6)) * imu_sigma + bias
    att = rng.standard_normal((n_att, 3)) * cfg.attitude_noise_rad
    gps_sigma = np.array([cfg.gps_pos_noise_m] * 3 + [cfg.gps_vel_noise_m_s] * 3)
    gps = rng.standard_normal((n_gps, 6)) * gps_sigma
    anem = rng.standard_normal((n_anem, 3)) * cfg.anemometer_noise_m_s
    return imu, att, gps, anem
