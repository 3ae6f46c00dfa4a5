"""Synthetic sEMG, iEMG (Eq. 40) and the assist benefit (Eq. 41) against analytic values."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from pydantic import ValidationError

from upes_twin.wearer.emg import (
    EmgParams,
    benefit,
    carrier,
    iemg,
    rectify,
    sample_times,
    synthesize,
)

P = EmgParams()


def test_iemg_of_a_sine_is_2a_over_pi():
    # 64 samples per period, 100 whole periods at 2048 Hz: the discrete mean of |sin| over a
    # period of N samples is exactly (2/N) cot(pi/N); the continuous limit is 2/pi.
    amplitude, n_per = 0.7, 64
    k = np.arange(100 * n_per)
    x = amplitude * np.sin(2 * np.pi * k / n_per)
    assert_allclose(iemg(x), amplitude * 2 / n_per / np.tan(np.pi / n_per), rtol=1e-12)
    assert_allclose(iemg(x), 2 * amplitude / np.pi, rtol=1e-3)


def test_iemg_of_gaussian_noise_is_s_sqrt_2_over_pi():
    # Relative standard error of mean|x| is sqrt(pi/2 - 1)/sqrt(N) = 0.17 % for N = 2e5;
    # the tolerance of 1 % is about six of them.
    s = 0.3
    x = np.random.default_rng(1).normal(0.0, s, 200_000)
    assert_allclose(iemg(x), s * np.sqrt(2 / np.pi), rtol=0.01)


def test_iemg_is_the_mean_of_the_rectified_signal():
    x = np.array([1.0, -2.0, 3.0, -4.0])
    assert_allclose(rectify(x), [1, 2, 3, 4])
    assert iemg(x) == pytest.approx(2.5)
    with pytest.raises(ValueError):
        iemg(np.array([]))


def test_benefit_eq41():
    assert benefit(0.6, 1.0) == pytest.approx(0.4)
    assert benefit(1.0, 1.0) == 0.0
    assert benefit(1.5, 1.0) == pytest.approx(-0.5)  # more effort with the device
    with pytest.raises(ValueError):
        benefit(1.0, 0.0)


def test_carrier_has_unit_variance_and_the_emg_band():
    x = carrier(400_000, P, np.random.default_rng(2))
    assert_allclose(np.var(x), 1.0, rtol=0.03)
    spectrum = np.abs(np.fft.rfft(x)) ** 2
    f = np.fft.rfftfreq(x.size, 1 / P.sample_rate_hz)
    outside = spectrum[(f < 5) | (f > 700)].sum() / spectrum.sum()
    inside = spectrum[(f >= P.band_low_hz) & (f <= P.band_high_hz)].sum() / spectrum.sum()
    assert outside < 0.01
    assert inside > 0.9


def test_emg_of_constant_activation_has_the_expected_amplitude():
    # x = g a c1 + n0 c2 with unit-variance carriers: std sqrt((g a)^2 + n0^2), Gaussian.
    t = np.array([0.0, 60.0])
    for a in (0.0, 0.05, 0.5):
        _, x = synthesize(t, np.full(2, a), P, np.random.default_rng(3))
        sd = np.hypot(P.amplitude_mv * a, 1e-3 * P.noise_floor_uv)
        assert_allclose(iemg(x), sd * np.sqrt(2 / np.pi), rtol=0.03)


def test_emg_is_sampled_at_2048_hz_and_follows_the_activation():
    t = np.linspace(0.0, 2.0, 401)
    a = np.where(t < 1.0, 0.1, 0.4)
    te, x = synthesize(t, a, P, np.random.default_rng(4))
    assert P.sample_rate_hz == 2048.0
    assert_allclose(np.diff(te), 1 / 2048, rtol=1e-9)
    assert te.size == sample_times(2.0, P).size == 4097
    ratio = iemg(x[te > 1.1]) / iemg(x[te < 0.9])
    assert ratio == pytest.approx(4.0, rel=0.1)


def test_same_seed_same_emg_other_seed_other_emg():
    t = np.linspace(0.0, 1.0, 201)
    a = np.linspace(0.0, 0.3, 201)
    _, x1 = synthesize(t, a, P, np.random.default_rng(7))
    _, x2 = synthesize(t, a, P, np.random.default_rng(7))
    _, x3 = synthesize(t, a, P, np.random.default_rng(8))
    np.testing.assert_array_equal(x1, x2)
    assert not np.array_equal(x1, x3)


def test_emg_params_are_validated():
    with pytest.raises(ValidationError):
        EmgParams(band_high_hz=1100.0)  # above the 1024 Hz Nyquist frequency
    with pytest.raises(ValidationError):
        EmgParams(band_low_hz=500.0, band_high_hz=450.0)
    with pytest.raises(ValidationError):
        EmgParams(amplitude_mv=float("nan"))
    with pytest.raises(ValidationError):
        EmgParams(gain=1.0)
