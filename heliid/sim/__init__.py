"""The flight simulator: compiled fixed-step RK4 loop, batches, manoeuvres, wind, sensors, controllers.

See docs/simulator.md. ``simulate`` flies one flight, ``simulate_batch`` many in parallel; controllers
(stabilizer, baselines, H-infinity) all follow :class:`Controller` (a numba step function called inside
the compiled loop).
"""

from heliid.sim import manoeuvres, wind
from heliid.sim.controller import (
    INPUT_NAMES,
    MEAS_CHANNELS,
    REF_CHANNELS,
    STEP_FUNCTION_TYPE,
    STEP_SIGNATURE,
    Controller,
    OpenLoop,
)
from heliid.sim.engine import FailureLimits, FlightSetup, run_setups
from heliid.sim.manoeuvres import MANOEUVRES, Manoeuvre, build_manoeuvre
from heliid.sim.result import SimResult
from heliid.sim.sensors import SensorConfig
from heliid.sim.simulate import actuator_limits, simulate, simulate_batch
from heliid.sim.stabilizer import BaselineStabilizer
from heliid.sim.wind import WindField

__all__ = [
    "simulate", "simulate_batch", "SimResult", "Controller", "OpenLoop", "BaselineStabilizer",
    "MEAS_CHANNELS", "REF_CHANNELS", "INPUT_NAMES", "STEP_SIGNATURE", "STEP_FUNCTION_TYPE",
    "SensorConfig", "FailureLimits", "FlightSetup", "run_setups", "actuator_limits",
    "Manoeuvre", "MANOEUVRES", "build_manoeuvre", "manoeuvres", "WindField", "wind",
]
