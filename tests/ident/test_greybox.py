"""Grey-box output error through the simulator: recovers perturbed physical parameters (fixed seed)."""

import numpy as np
import pytest

from heliid.errors import IdentificationError
from heliid.ident.greybox import GreyBox, PlaybackController
from heliid.model import HelicopterParams
from heliid.sim import OpenLoop, manoeuvres, simulate

#: the multisine's four whole 10 s periods (2 s lead). Two periods (25 s flight) were enough only while the
#: raw-GPS stabilizer shook the hover; on the quiet default they left k_beta 0.3 % = 5.3 CR off, four
#: periods put seeds 1-6 within 3 CR (max |err|/CR 2.97, 1.23, 1.17, 1.79, 0.73, 1.39)
FIT_SEGMENT = (2.0, 42.0)


@pytest.fixture(scope="module")
def flight():
    p = HelicopterParams.paper()
    r = simulate(p, manoeuvres.multisine("all", duration_s=45.0, period_s=10.0, height_m=5.0), seed=3)
    assert r.failure is None
    return p, r.to_flight()


def test_playback_reproduces_open_loop_constant_commands():
    p = HelicopterParams.paper()
    u = np.array([0.01, -0.002, 0.0, 0.02])
    a = simulate(p, manoeuvres.hover(1.0), controller=OpenLoop(u), seed=0)
    b = simulate(p, manoeuvres.hover(1.0), controller=PlaybackController(np.tile(u, (200, 1)), 0.005), seed=0)
    np.testing.assert_array_equal(a.tables["truth"].to_numpy(), b.tables["truth"].to_numpy())


def test_greybox_recovers_rotor_parameters_within_3cr(flight):
    p, f = flight
    names = ["k_beta", "k_lat", "k_lon"]
    p0 = p.replace(k_beta=p.k_beta * 1.2, k_lat=p.k_lat * 1.1, k_lon=p.k_lon * 0.9)
    res = GreyBox(p0, names=names, outputs=("phi", "theta", "p", "q", "r"), max_iter=8).fit(
        [f], segments=[[FIT_SEGMENT]])
    truth = np.array([getattr(p, n) for n in names])
    assert res.converged
    assert np.all(np.abs(res.values - truth) < 0.05 * truth), res.values
    # 3 sigma per parameter: with three parameters a 2-sigma check fails by chance ~14 % of the time
    assert np.all(np.abs(res.values - truth) < 3 * res.cr), (res.values - truth) / res.cr
    assert res.correlation.shape == (3, 3) and np.allclose(np.diag(res.correlation), 1.0)


def test_greybox_bad_names(flight):
    p, _ = flight
    with pytest.raises(IdentificationError, match="not a numeric helicopter parameter"):
        GreyBox(p, names=["k_beta", "warp_drive"])


def _synthetic_flight_path(seed=0, T=60.0, dt=0.005, gps_hz=10.0, bias=(0.03, -0.02, 0.04)):
    """A known trajectory (closed form), its specific force with noise and a bias, GPS fixes with noise."""
    import pandas as pd

    from heliid.ident.greybox import _euler_to_rnb

    rng = np.random.default_rng(seed)
    t = np.arange(int(T / dt)) * dt
    w = np.array([0.7, 2.3, 1.1])
    amp = {"n": (0.5, 0.1), "e": (0.4, 0.15), "d": (0.3, 0.1)}
    pos = np.column_stack([[-1.0, 0.5, -1.0][i] - a * np.sin(w[0] * t + i) - b * np.sin(w[1] * t + 2 * i)
                           for i, (a, b) in enumerate(amp.values())])
    vel = np.column_stack([-a * w[0] * np.cos(w[0] * t + i) - b * w[1] * np.cos(w[1] * t + 2 * i)
                           for i, (a, b) in enumerate(amp.values())])
    acc = np.column_stack([a * w[0] ** 2 * np.sin(w[0] * t + i) + b * w[1] ** 2 * np.sin(w[1] * t + 2 * i)
                           for i, (a, b) in enumerate(amp.values())])
    eul = np.column_stack([0.1 * np.sin(w[2] * t), 0.08 * np.cos(0.9 * t), 0.3 * np.sin(0.2 * t)])
    R = _euler_to_rnb(eul[:, 0], eul[:, 1], eul[:, 2])
    g = 9.80665
    f_b = np.einsum("nji,nj->ni", R, acc - np.array([0.0, 0.0, g])) + np.array(bias)
    f_b += 0.05 * rng.standard_normal(f_b.shape)
    tg = np.arange(0.0, T - dt, 1.0 / gps_hz)
    pg = np.column_stack([np.interp(tg, t, pos[:, i]) for i in range(3)]) + 0.05 * rng.standard_normal((len(tg), 3))
    vg = np.column_stack([np.interp(tg, t, vel[:, i]) for i in range(3)]) + 0.05 * rng.standard_normal((len(tg), 3))
    cols = {"time": t, "phi": eul[:, 0], "theta": eul[:, 1], "psi": eul[:, 2],
            "ax": f_b[:, 0], "ay": f_b[:, 1], "az": f_b[:, 2]}
    for i, c in enumerate("ned"):
        cols[f"pos_{c}"] = np.interp(t, tg, pg[:, i])
        cols[f"vel_{c}"] = np.interp(t, tg, vg[:, i])
    v_b = np.einsum("nji,nj->ni", R, vel)
    df = pd.DataFrame(cols)
    return df, tg, pos, v_b


@pytest.mark.parametrize("with_times", [True, False])
def test_flight_path_reconstruction_against_closed_form(with_times):
    from heliid.ident.greybox import reconstruct_flight_path

    df, tg, pos, v_b = _synthetic_flight_path()
    out = reconstruct_flight_path(df, gps_times=tg) if with_times else reconstruct_flight_path(df, gps_hz=10.0)
    m = (df["time"] > 2.0) & (df["time"] < 58.0)
    err_h = np.sqrt(np.mean((np.asarray(out["pos_d"])[m] - pos[m, 2]) ** 2))
    err_gps = np.sqrt(np.mean((np.asarray(df["pos_d"])[m] - pos[m, 2]) ** 2))
    assert err_gps > 0.03  # the fixes themselves: 5 cm noise (less between fixes, by the interpolation)
    assert err_h < 0.012, err_h
    for i, c in enumerate("uvw"):
        err_v = np.sqrt(np.mean((np.asarray(out[c])[m] - v_b[m, i]) ** 2))
        assert err_v < 0.015, (c, err_v)


def test_flight_path_table_without_accelerometer_keeps_gps():
    from heliid.ident.greybox import flight_path_table

    df, *_ = _synthetic_flight_path(T=5.0)
    out, note = flight_path_table(df.drop(columns=["ay"]), df.drop(columns=["ay"]))
    assert "no ay" in note
    np.testing.assert_array_equal(out["pos_d"], df["pos_d"])


def test_greybox_covariances_and_bad_cr_method(flight):
    p, f = flight
    with pytest.raises(IdentificationError, match="cr_method"):
        GreyBox(p, cr_method="bootstrap")
    res = GreyBox(p.replace(k_beta=p.k_beta * 1.1), names=["k_beta"], outputs=("phi", "theta", "p", "q"),
                  max_iter=4).fit([f], segments=[[FIT_SEGMENT]])
    assert res.cr_method == "window" and set(res.covariances) == {"fisher", "morelli", "window"}
    np.testing.assert_allclose(res.cr, res.cr_by("window"))
    # residuals of a window-wise simulation are coloured: both corrections widen the plain Fisher bound
    assert res.cr_by("window")[0] > res.cr_by("fisher")[0]
    assert res.cr_by("morelli")[0] > res.cr_by("fisher")[0]


def test_simulated_skid_contact_ends_the_window_samples():
    from heliid.ident.verify import flight_table

    p = HelicopterParams.paper()
    f = simulate(p, manoeuvres.hover(4.0, height_m=1.0), seed=2).to_flight()
    df = flight_table(f, rate_hz=None)
    df["delta_col"] = df["delta_col"] - 0.005  # played back, this collective sinks the model onto its skids
    gb = GreyBox(p, names=["k_beta"], outputs=("phi", "theta", "az"))
    gb._notes, gb._contacts = [], set()
    wins = gb._windows([df], [[(1.0, 3.0)]])
    (pred,) = gb._predict_many([np.zeros(1)], wins)
    assert gb._contacts == {0}
    nan = np.isnan(pred[0][:, 0])
    assert 0 < nan.sum() < len(nan) and nan[-1] and not nan[0]  # finite up to the contact, left out after
