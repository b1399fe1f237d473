"""A deadbeat discrete pole (z = 0) gives a finite, fast, well-damped equivalent pole, not NaN."""

import numpy as np

from heliid.validate.discrete import equivalent_s_poles
from heliid.validate.linear import _damping


def test_deadbeat_pole_is_finite_fast_and_damped():
    h = 0.005
    z = np.array([0.0, 0.9, 0.5 + 0.5j])
    s = equivalent_s_poles(z, h)
    assert np.all(np.isfinite(s))
    wn, zeta = _damping(s)
    assert s[0].real < -1e5 and zeta[0] == 1.0
    np.testing.assert_allclose(s[1:], np.log(z[1:].astype(complex)) / h)
