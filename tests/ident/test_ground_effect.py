"""Ground-effect scale (and accelerometer bias) from simulated flights with known truth: take-off, hover steps
from z ~ 0.8 R up to ~2.3 R (where ground effect fades), landing; noisy and noise-free sensors."""

import numpy as np
import pytest

from heliid.errors import IdentificationError
from heliid.ident.ground_effect import fit_ground_effect
from heliid.model import HelicopterParams
from heliid.sim import manoeuvres, simulate
from heliid.sim.manoeuvres import EXCITATION_RATE_HZ, REFERENCE_RATE_HZ, Manoeuvre
from heliid.sim.sensors import SensorConfig

PAPER = HelicopterParams.paper()


def _min_jerk(tau):
    tau = np.clip(tau, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


def height_steps(levels_m=(0.4, 0.65, 1.0, 1.6), hold_s=6.0, move_s=4.0, climb_s=5.0, land_s=8.0, ground_s=3.0,
                 skid_m=0.20) -> Manoeuvre:
    """A ground-effect test flight: on the skids, take-off, hover at each CG height of ``levels_m`` (min-jerk
    moves between them), landing to 3 cm below skid contact, on the skids. Hub heights z/R 0.6 (lift-off)
    to 2.3 with the default levels: the low holds carry the ground effect, the high one pins the bias."""
    knots = [(0.0, skid_m), (ground_s, skid_m)]
    t = ground_s
    for k, h in enumerate(levels_m):
        t += climb_s if k == 0 else move_s
        knots.append((t, h))
        t += hold_s
        knots.append((t, h))
    t += land_s
    knots += [(t, skid_m - 0.03), (t + ground_s, skid_m - 0.03)]
    d = t + ground_s
    tt = np.arange(int(round(d * REFERENCE_RATE_HZ)) + 1) / REFERENCE_RATE_HZ
    h, v, a = np.full(tt.size, skid_m), np.zeros(tt.size), np.zeros(tt.size)
    for (ta, ha), (tb, hb) in zip(knots[:-1], knots[1:]):
        m = (tt >= ta) & (tt <= tb)
        tau, T = (tt[m] - ta) / (tb - ta), tb - ta
        h[m] = ha + (hb - ha) * _min_jerk(tau)
        v[m] = (hb - ha) * 30.0 * tau**2 * (1.0 - tau) ** 2 / T
        a[m] = (hb - ha) * 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / T**2
    ref = np.zeros((tt.size, 10))
    ref[:, 2], ref[:, 5], ref[:, 8] = -h, -v, -a
    segs = [{"kind": "manoeuvre", "name": "height_steps", "t_start": 0.0, "t_end": d},
            {"kind": "phase", "name": "ground", "t_start": 0.0, "t_end": ground_s},
            {"kind": "phase", "name": "landing", "t_start": t - land_s, "t_end": t},
            {"kind": "phase", "name": "ground", "t_start": t, "t_end": d}]
    return Manoeuvre("height_steps", "take-off, hover steps, landing (ground-effect test)", d, np.zeros((2, 4)),
                     1.0 / EXCITATION_RATE_HZ, ref, 1.0 / REFERENCE_RATE_HZ, segs, "ground",
                     {"levels_m": list(levels_m), "hold_s": hold_s})


def _true_az_bias(r) -> float:
    """The flight's accelerometer z bias (drawn once per flight): measured minus true specific force."""
    imu, tr = r.tables["imu"], r.tables["truth"]
    return float(np.mean(imu["az"] - np.interp(imu["time"], tr["time"], tr["az"])))


@pytest.mark.parametrize("truth", [1.0, 0.6])
def test_ge_scale_recovered(truth):
    r = simulate(PAPER.replace(ge_scale=truth), height_steps(), seed=4)
    assert r.failure is None, r.failure
    res = fit_ground_effect([r.to_flight()], PAPER.replace(ge_scale=0.8))
    assert abs(res.ge_scale - truth) < 0.1 * truth
    assert abs(res.ge_scale - truth) < 3 * res.cr, (res.ge_scale, res.cr)
    bias = _true_az_bias(r)
    assert abs(res.az_bias - bias) < 3 * res.az_bias_cr, (res.az_bias, res.az_bias_cr, bias)
    assert res.z_over_R_range[0] < 0.7 and res.z_over_R_range[1] > 2.0
    # measured thrust ratio grows toward the ground, as the law does
    ratios = [row["ratio_measured"] for row in res.table]
    assert ratios[1] > ratios[-3] > 1.0


def test_accelerometer_bias_is_told_apart_by_the_height_steps():
    """A 0.07 m/s^2 accelerometer bias (sensor bias sigma 0.1): taken as zero it moves ge_scale 5 % (over 6
    CR); estimated beside it from the height steps, both come out within 3 CR."""
    r = simulate(PAPER, height_steps(), seed=4, sensors=SensorConfig(accel_bias_m_s2=0.1))
    f = r.to_flight()
    bias = _true_az_bias(r)
    assert abs(bias) > 0.05
    res = fit_ground_effect([f], PAPER.replace(ge_scale=0.8))
    assert abs(res.ge_scale - 1.0) < 3 * res.cr and abs(res.az_bias - bias) < 3 * res.az_bias_cr
    blind = fit_ground_effect([f], PAPER.replace(ge_scale=0.8), estimate_bias=False)
    assert abs(blind.ge_scale - 1.0) > 3 * blind.cr
    assert any("bias not estimated" in n for n in blind.notes)


def test_ge_scale_noise_free_sensors():
    """Perfect sensors: the equation error is exact up to the servo reconstruction and the lift-off edges."""
    r = simulate(PAPER.replace(ge_scale=0.6), height_steps(), seed=4, sensors=SensorConfig(noise=False))
    res = fit_ground_effect([r.to_flight()], PAPER.replace(ge_scale=1.0))
    assert abs(res.ge_scale - 0.6) < 0.003, res.ge_scale
    assert abs(res.az_bias) < 2e-3


def test_two_flights_have_their_own_accelerometer_bias():
    flights, biases = [], []
    for seed in (5, 6):
        r = simulate(PAPER, height_steps(levels_m=(0.4, 0.8, 1.6)), seed=seed)
        assert r.failure is None
        flights.append(r.to_flight())
        biases.append(_true_az_bias(r))
    res = fit_ground_effect(flights, PAPER.replace(ge_scale=0.8))
    assert len(res.az_biases) == 2 and res.az_bias == res.az_biases[0]
    assert abs(res.ge_scale - 1.0) < 3 * res.cr, (res.ge_scale, res.cr)
    for est, cr, tru in zip(res.az_biases, res.az_biases_cr, biases):
        assert abs(est - tru) < 3 * cr, (est, cr, tru)


def test_constant_low_hover_is_refused_not_biased():
    """At one height ground effect is a constant offset in az, as the bias is: a one-line error, unless the
    bias is declared known (then the answer carries a note)."""
    r = simulate(PAPER, manoeuvres.hover(20.0, height_m=0.5), seed=1, sensors=SensorConfig(noise=False))
    f = r.to_flight()
    with pytest.raises(IdentificationError, match="cannot be told apart"):
        fit_ground_effect([f], PAPER.replace(ge_scale=0.8))
    res = fit_ground_effect([f], PAPER.replace(ge_scale=0.8), estimate_bias=False)
    assert abs(res.ge_scale - 1.0) < 0.01  # right here only because these sensors have no bias
    with pytest.raises(IdentificationError, match="estimate_bias must be"):
        fit_ground_effect([f], PAPER, estimate_bias="yes")


def test_high_hover_has_no_ground_effect_data():
    p = HelicopterParams.paper()
    f = simulate(p, manoeuvres.hover(5.0, height_m=5.0), seed=1).to_flight()
    with pytest.raises(IdentificationError, match="ground effect needs take-off"):
        fit_ground_effect([f], p)
    assert np.isfinite(p.ge_scale)
