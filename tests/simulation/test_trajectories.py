"""References: boundary conditions and derivatives checked by finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from dhdyn.simulation import Quintic, Sinusoid

FD_STEP = 1e-6
FD_TOL = 1e-6  # central differences of smooth functions at h = 1e-6


def central(f, t, h=FD_STEP):
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize("make", ["quintic", "sine"])
def test_rates_are_the_derivatives_of_the_positions(make, rng):
    if make == "quintic":
        ref = Quintic([0.1, -0.2, 0.0], [0.6, 0.3, 0.15], duration=1.3, t_start=0.2)
    else:
        ref = Sinusoid([0.1, -0.2, 0.0], [0.3, 0.2, 0.05], frequency=[0.5, 1.0, 0.7], phase=0.3)
    t = rng.uniform(0.25, 1.45, size=20)
    q, qd, qdd = ref.evaluate(t)
    assert q.shape == qd.shape == qdd.shape == (20, 3)
    np.testing.assert_allclose(qd, central(lambda s: ref.evaluate(s)[0], t), atol=FD_TOL)
    np.testing.assert_allclose(qdd, central(lambda s: ref.evaluate(s)[1], t), atol=FD_TOL)
    q1, qd1, qdd1 = ref.evaluate(float(t[0]))
    np.testing.assert_allclose(np.stack([q1, qd1, qdd1]), np.stack([q[0], qd[0], qdd[0]]))


def test_quintic_rests_at_both_ends_and_holds_outside():
    start, goal = np.array([0.1, -0.2]), np.array([0.6, 0.3])
    ref = Quintic(start, goal, duration=2.0, t_start=0.5)
    q, qd, qdd = ref.evaluate(np.array([0.0, 0.5, 1.5, 2.5, 4.0]))
    np.testing.assert_allclose(q[[0, 1]], [start, start])
    np.testing.assert_allclose(q[2], 0.5 * (start + goal))  # s(1/2) = 1/2 by symmetry
    np.testing.assert_allclose(q[[3, 4]], [goal, goal])
    np.testing.assert_allclose(qd[[0, 1, 3, 4]], 0.0, atol=1e-15)
    np.testing.assert_allclose(qdd[[0, 1, 2, 3, 4]], 0.0, atol=1e-12)  # qdd(mid) = 0 too
    # peak speed of the quintic: 15/8 (goal - start) / duration
    np.testing.assert_allclose(qd[2], 15 / 8 * (goal - start) / 2.0)


def test_bad_references_are_rejected():
    with pytest.raises(ValueError, match="duration must be a positive"):
        Quintic([0.0], [1.0], duration=0.0)
    with pytest.raises(ValueError, match=r"q_goal must have shape \(2,\)"):
        Quintic([0.0, 0.0], [1.0], duration=1.0)
    with pytest.raises(ValueError, match="center contains NaN"):
        Sinusoid([np.nan], [1.0], frequency=1.0)
