"""The nonlinear simulator's small-signal response equals ``linearize()`` (times the command hold).

Independent check of the frequency-domain truth used by issue 4's accuracy targets: four noise-free,
still-air hover flights with the stabilizer engaged, each with a small sine on one input at the same
frequency; the first Fourier coefficients of the four measured commands U and the responses Y give the
plant's 4x4 response H = Y U^-1 at that frequency whatever the feedback does (a linear plant: y = H u for
every u). Oracle: the full 23-state linearization, times exp(-j w T/2) for the 200 Hz zero-order hold on
the commands. The stabilizer flies on its navigation filter: on raw GPS its height loop made the
collective 4x the excitation near 12 rad/s (0.016 rad, 80 % of the hover trim collective), where the
thrust's curvature took 0.65 dB off az/delta_col (docs/simulator.md).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

INPUTS = ("delta_lat", "delta_lon", "delta_ped", "delta_col")
OUTPUTS = ("p", "q", "r", "az")
AMPLITUDES = (0.01, 0.01, 0.02, 0.004)  # rad of command, per input


def _plant_response(params, w0, navigation_filter=True):
    from heliid.sim import manoeuvres, simulate
    from heliid.sim.sensors import SensorConfig
    from heliid.sim.stabilizer import BaselineStabilizer

    T, dt = 60.0, 1.0 / manoeuvres.EXCITATION_RATE_HZ
    tt = np.arange(int(T / dt) + 1) * dt
    n_per = int(40.0 * w0 / (2 * np.pi))
    t1 = T - 0.5
    t0 = t1 - n_per * 2 * np.pi / w0          # a whole number of periods after the transient
    U, Y = [], []
    for k in range(4):
        exc = np.zeros((tt.size, 4))
        exc[:, k] = AMPLITUDES[k] * np.sin(w0 * tt) * (tt > 5.0)
        man = dataclasses.replace(manoeuvres.hover(T), excitation=exc, excitation_dt=dt)
        res = simulate(params, man, seed=1, sensors=SensorConfig(noise=False),
                       controller=BaselineStabilizer(params, navigation_filter=navigation_filter))
        assert not res.failed, res.failure
        f = res.to_flight()

        def coef(table, name, f=f):
            t = np.asarray(f.tables[table]["time"], float)
            x = np.asarray(f.tables[table][name], float)
            m = (t >= t0) & (t < t1)
            return 2.0 * np.mean((x[m] - x[m].mean()) * np.exp(-1j * w0 * t[m]))

        U.append([coef("actuators", c) for c in INPUTS])
        Y.append([coef("truth", o) for o in OUTPUTS])
    return np.array(Y).T @ np.linalg.inv(np.array(U).T)


@pytest.fixture(scope="module")
def helicopter():
    from heliid.model import HelicopterParams, linearize, trim

    params = HelicopterParams.paper()
    lin = linearize(params, trim(params, height=5.0))
    return params, lin


@pytest.mark.parametrize("w0", [3.0, 12.0])
def test_on_axis_responses_match_the_linearization(helicopter, w0):
    params, lin = helicopter
    H = _plant_response(params, w0)
    A, B = lin.A, lin.B
    x = np.linalg.solve(1j * w0 * np.eye(A.shape[0]) - A, B.astype(complex))
    k = {s: lin.states.index(s) for s in ("p", "q", "r", "u", "v", "w", "phi", "theta", "psi")}
    rows = np.array([x[k["p"]], x[k["q"]], x[k["r"]],
                     (A[k["w"]] @ x) - A[k["w"], [k["phi"], k["theta"], k["psi"]]] @ x[[k["phi"], k["theta"], k["psi"]]]
                     + B[k["w"]]])  # az: specific force = w' without gravity (hover, zero body velocity)
    truth = rows[:, [lin.inputs.index(u) for u in INPUTS]] * np.exp(-0.5j * w0 / 200.0)
    for j in range(4):  # p/lat, q/lon, r/ped, az/col
        L = np.log(H[j, j] / truth[j, j])
        assert abs(L.real) * 20 / np.log(10) < 0.1 and abs(np.degrees(L.imag)) < 0.3, \
            (OUTPUTS[j], INPUTS[j], L.real * 8.686, np.degrees(L.imag))
