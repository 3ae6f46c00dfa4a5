"""The quintic of Eq. 38 and its general boundary-value form: pure polynomial arithmetic.

Chu et al., Actuators 2022, 11, 231, Eq. 38: x(t) = h [10 s^3 - 15 s^4 + 6 s^5], s = t / t_f, a move
by h with zero rate and acceleration at both ends. :func:`quintic_coefficients` gives the quintic
from any value, rate and acceleration to a value at rest (Eq. 38 when starting at rest);
:func:`quintic_eval` evaluates a quintic and its first two derivatives. The force trajectories
(:mod:`upes_twin.sim.trajectories`), the mode manager (:mod:`upes_twin.control.modes`) and the
wearer's lift (:mod:`upes_twin.wearer.lift`) all use these, so the formula lives once, below
every layer that needs it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FArray = NDArray[np.float64]


def quintic_coefficients(x0: float, v0: float, a0: float, x1: float, duration_s: float) -> FArray:
    """Coefficients b0..b5 of x(s) = sum b_i s^i, s = tau / T in [0, 1], from value x0, rate
    v0 [1/s] and acceleration a0 [1/s^2] to x1 with zero rate and acceleration after T [s].

    Units follow x (e.g. N, N/s, N/s^2). With v0 = a0 = 0 this is Eq. 38:
    b = (x0, 0, 0, 10 h, -15 h, 6 h), h = x1 - x0.
    """
    h, vt, at2 = x1 - x0, v0 * duration_s, a0 * duration_s**2
    return np.array(
        [
            x0,
            vt,
            0.5 * at2,
            10.0 * h - 6.0 * vt - 1.5 * at2,
            -15.0 * h + 8.0 * vt + 1.5 * at2,
            6.0 * h - 3.0 * vt - 0.5 * at2,
        ]
    )


#: Eq. 38's normalised shape, the unit move 0 -> 1 from rest: (0, 0, 0, 10, -15, 6).
EQ38 = quintic_coefficients(0.0, 0.0, 0.0, 1.0, 1.0)


def quintic_eval(coeffs: ArrayLike, s: ArrayLike) -> tuple[FArray, FArray, FArray]:
    """Value, d/ds and d^2/ds^2 of sum b_i s^i at s clipped to [0, 1].

    ``coeffs`` (..., 6) broadcasts against ``s`` (...): one quintic per element or one for all.
    """
    b = np.asarray(coeffs, dtype=float)
    s = np.clip(s, 0.0, 1.0)
    x = b[..., 0] + b[..., 1] * s
    v = b[..., 1] + 0.0 * s
    a = 0.0 * s
    for i in range(2, 6):
        x = x + b[..., i] * s**i
        v = v + (i * b[..., i]) * s ** (i - 1)
        a = a + (i * (i - 1) * b[..., i]) * s ** (i - 2)
    return x, v, a


def quintic_profile(s: ArrayLike) -> tuple[FArray, FArray, FArray]:
    """Eq. 38's normalised shape 10 s^3 - 15 s^4 + 6 s^5 and its first two derivatives with
    respect to s [-], for s clipped to [0, 1]."""
    return quintic_eval(EQ38, s)
