"""The assist trajectories of Eqs. 38 and 39."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pydantic import ValidationError

from upes_twin.quintic import EQ38, quintic_coefficients, quintic_eval, quintic_profile
from upes_twin.sim.trajectories import Quintic, Step, evaluate, jump_times

T = np.arange(0, 20.0001, 0.005)


def test_quintic_matches_eq38_values_and_boundary_conditions():
    ref = evaluate([Quintic(t0=0, tf=10, to=260)], T)
    s = T[T < 10] / 10
    assert_allclose(ref[T < 10, 0], 260 * (10 * s**3 - 15 * s**4 + 6 * s**5), atol=1e-9)
    assert_allclose(ref[T >= 10], [[260, 0, 0]] * int(np.sum(T >= 10)), atol=1e-9)
    # Zero rate and acceleration at both ends; half the target at half the time (symmetry).
    assert_allclose(ref[0], [0, 0, 0], atol=1e-12)
    assert_allclose(ref[np.searchsorted(T, 5.0), 0], 130.0, atol=1e-9)
    # Peak rate of the quintic is 1.875 h / tf at mid-time.
    assert_allclose(ref[:, 1].max(), 1.875 * 260 / 10, rtol=1e-6)


def test_rate_and_acceleration_are_the_derivatives():
    ref = evaluate([Quintic(t0=2, tf=6, to=140)], T)
    assert_allclose(np.gradient(ref[:, 0], T)[1:-1], ref[1:-1, 1], atol=0.02)
    assert_allclose(np.gradient(ref[:, 1], T)[1:-1], ref[1:-1, 2], atol=0.05)


def test_eq39_discontinuous_trajectory():
    segs = [Quintic(t0=0, tf=10, to=260), Step(t0=10, to=100)]
    ref = evaluate(segs, T)
    k = np.searchsorted(T, 10.0)
    assert ref[k - 1, 0] == pytest.approx(260, abs=0.01)
    assert ref[k, 0] == 100
    assert jump_times(segs) == [10.0]
    assert jump_times([Quintic(to=140)]) == []


def test_bad_segments_are_refused_with_the_field_named():
    with pytest.raises(ValidationError, match="tf"):
        Quintic(tf=-1, to=140)
    with pytest.raises(ValidationError, match="to"):
        Step(to=float("nan"))


def test_shared_quintic_is_eq38_and_its_general_form_meets_the_boundary_conditions():
    """Eq. 38's shape 10 s^3 - 15 s^4 + 6 s^5 with its derivatives, bit for bit; the general
    quintic from (x0, v0, a0) reaches x1 at rest."""
    s = np.linspace(0.0, 1.0, 101)
    shape, rate, acc = quintic_profile(s)
    assert np.array_equal(shape, 10 * s**3 - 15 * s**4 + 6 * s**5)
    assert np.array_equal(rate, 30 * s**2 - 60 * s**3 + 30 * s**4)
    assert np.array_equal(acc, 60 * s - 180 * s**2 + 120 * s**3)
    assert_allclose(EQ38, [0, 0, 0, 10, -15, 6])
    b = quintic_coefficients(50.0, 12.0, -3.0, 200.0, 4.0)
    x, v, a = quintic_eval(b, np.array([0.0, 1.0]))
    assert_allclose(x, [50.0, 200.0], atol=1e-12)
    assert_allclose(v / 4.0, [12.0, 0.0], atol=1e-12)
    assert_allclose(a / 16.0, [-3.0, 0.0], atol=1e-12)
