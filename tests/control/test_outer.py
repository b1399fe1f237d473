"""The prescribed-performance loop (eqs. 26-32): formulas, clamping, mapping, settings checks."""

import math

import numpy as np
import pytest

from heliid.control.outer import (
    OuterLoopSettings,
    attitude_from_force,
    check_outer_settings,
    performance_function,
    ppc_force,
)
from heliid.errors import SynthesisError

M, C, K, PG = np.array([1.7, 1.6, 3.5]), np.array([1.1] * 3), np.array([0.16, 0.13, 0.06]), np.array([0.3, 0.4, 0.7])


def _run(err_p, err_v, psi=0.0, t=0.5, integ=None, tau0=(1.0, 1.0, 1.0), tinf=(0.3, 0.3, 0.2)):
    e, tau, f = np.zeros(3), np.zeros(3), np.zeros(3)
    integ = np.zeros(3) if integ is None else integ
    v = ppc_force(t, np.asarray(err_p, float), np.asarray(err_v, float), psi, np.zeros(3), 9.81, M, C, K, PG,
                  np.asarray(tau0, float), np.asarray(tinf, float), 0.995, np.full(3, 20.0), integ, True, 0.01,
                  e, tau, f)
    return v, e, tau, f, integ


def test_error_and_force_match_eqs_26_27_31():
    ep, ev = np.array([0.05, -0.02, 0.01]), np.array([0.1, 0.03, -0.02])
    v, e, tau, f, _ = _run(ep, ev)
    tau_ref = performance_function(0.5, np.ones(3), np.array([0.3, 0.3, 0.2]), C)
    np.testing.assert_allclose(tau, tau_ref)
    e_ref = (ev + M * ep) / tau_ref
    np.testing.assert_allclose(e, e_ref)
    u = -K / ((1 - e_ref**2) * tau_ref) * np.arctanh(e_ref)
    np.testing.assert_allclose(f, u + np.array([0, 0, -9.81]))
    assert v == 0


def test_heading_rotation_and_ned_integral():
    # an error due north seen at heading 90 deg is an error to the left (-y) of the heading frame
    _, e, _, _, integ = _run([0.1, 0.0, 0.0], [0.0, 0.0, 0.0], psi=math.pi / 2)
    assert e[0] == pytest.approx(0.0, abs=1e-12) and e[1] < 0
    assert integ[0] > 0 and integ[1] == pytest.approx(0.0, abs=1e-12)  # integral stays in NED axes


def test_bound_violation_is_clamped_and_counted():
    v, e, _, f, _ = _run([5.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert v == 1 and e[0] == pytest.approx(0.995) and np.all(np.isfinite(f))


def test_eq32_mapping():
    out = np.zeros(3)
    assert not attitude_from_force(np.array([0.0, 0.0, -9.81]), 0.35, 3.0, 16.0, out)
    np.testing.assert_allclose(out, [0.0, 0.0, 9.81], atol=1e-12)
    # forward acceleration -> nose down; rightward -> roll right; magnitude preserved when unsaturated
    f = np.array([1.0, 0.5, -9.81])
    attitude_from_force(f, 0.35, 3.0, 16.0, out)
    phi, theta, spec = out
    assert theta < 0 and phi > 0 and spec == pytest.approx(np.linalg.norm(f))
    thrust_dir = spec * np.array([-math.cos(phi) * math.sin(theta), math.sin(phi), -math.cos(phi) * math.cos(theta)])
    np.testing.assert_allclose(thrust_dir, f, atol=1e-12)
    assert attitude_from_force(np.array([0.0, 0.0, 5.0]), 0.35, 3.0, 16.0, out)  # cannot pull down
    assert out[2] == pytest.approx(3.0)


def test_settings_checks():
    check_outer_settings(OuterLoopSettings())
    with pytest.raises(SynthesisError, match="eq. 29"):
        check_outer_settings(OuterLoopSettings(c=[1.1, 1.7, 1.1]))
    with pytest.raises(SynthesisError, match="unknown"):
        OuterLoopSettings.from_dict({"gain": 1})
    s = OuterLoopSettings()
    assert s.tau_inf == pytest.approx([m * a for m, a in zip(s.m, s.pos_allow_m)])
