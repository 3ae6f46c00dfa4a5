"""The metrics of Tables 4 and 6 and of the jump tests, on signals with known answers."""

import numpy as np
import pytest

from upes_twin.sim import metrics

T = np.arange(0, 20.0001, 0.005)


def test_tracking_errors_of_a_known_sine():
    xd = np.full(T.size, 100.0)
    y = xd + 2.0 * np.sin(2 * np.pi * T)  # RMSE of a sine of amplitude a is a / sqrt(2)
    m = metrics.tracking(y, xd)
    assert m["max_abs_error_N"] == pytest.approx(2.0, rel=1e-3)
    assert m["rmse_N"] == pytest.approx(2.0 / np.sqrt(2), rel=1e-3)


def _jump_signals(overshoot: float, ringing: bool):
    xd = np.where(T < 10, 260.0, 100.0)
    tau = T - 10
    y = np.where(T < 10, 260.0, 100.0 + 160.0 * np.exp(-tau / 0.5))
    if ringing:
        y = np.where(T < 10, 260.0, 100.0 + 160 * np.exp(-tau / 2) * np.cos(2 * np.pi * tau))
    elif overshoot:
        y = y - overshoot * np.where(T < 10, 0, np.exp(-((tau - 2) ** 2)))
    u = np.where((T >= 10) & (T < 11), 0.0, 2.0)
    return y, xd, u


def test_overdamped_return_has_no_crossing():
    y, xd, u = _jump_signals(0.0, False)
    m = metrics.jump_response(T, y, xd, u, 10.0)
    assert m["overshoot_N"] == 0.0 and m["zero_crossings"] == 0
    # 160 exp(-t/0.5) falls into the 2 % band (3.2 N) at t = 0.5 ln 50.
    assert m["settling_s"] == pytest.approx(0.5 * np.log(50), abs=0.01)
    assert m["saturated_s"] == pytest.approx(1.0, abs=0.01)


def test_ringing_return_counts_crossings_and_overshoot():
    y, xd, u = _jump_signals(0.0, True)
    m = metrics.jump_response(T, y, xd, u, 10.0)
    # Passing below 100 N on a downward jump is the overshoot: 160 e^{-0.25} at t = 0.5 s.
    assert m["overshoot_N"] == pytest.approx(160 * np.exp(-0.25), rel=0.01)
    assert m["undershoot_N"] == pytest.approx(160 * np.exp(-0.5), rel=0.01)
    assert m["zero_crossings"] >= 5


def test_crossings_ignore_noise_inside_the_band():
    err = np.r_[np.full(10, -50.0), 0.5 * np.sin(np.arange(200.0))]
    assert metrics.count_crossings(err, band=1.0) == 0
    assert metrics.count_crossings(np.r_[err, [5.0, -5.0]], band=1.0) == 2
