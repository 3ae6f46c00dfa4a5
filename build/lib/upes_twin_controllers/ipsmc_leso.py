"""IPSMC-LESO of Chu et al. 2022 (Section 4.2, Eqs. 29-35), the massless proxy solved implicitly.

Read literally at 200 Hz, Eqs. 34-35 fail twice: the explicit-Euler update of the proxy (Eq. 34,
ẋp = -(kp/kd) xp + ...) has the factor 1 - T kp/kd = -2.0 (shoulder) and -3.3 (elbow) per sample,
so it diverges, and σ sgn(ψ) in Eq. 35 makes the voltage switch by ±σ/b0 = ±5 V every sample.
The paper's reference 18 (Kikuuwe, Yasukouchi, Fujimoto, Yamamoto, IEEE T-RO 26(4), 2010)
implements the massless proxy by solving its sliding condition implicitly (backward Euler) each
sample, where the set-valued SGN turns into a saturation in closed form. That is what this module
does (/work/shared/MODELING.md, "The proxy law").

Derivation. The LESO gives x̂q = x̂1 and ẋq = x̂2. With m_pm = 0, Eq. 33 is the inclusion

    0 ∈ σ SGN(s_p) - kp (xp - x̂q) - kd (ẋp - ẋq),   s_p = ẋd - ẋp + λ (xd - xp)     (Eq. 29)

with SGN(0) = [-1, 1]. Backward Euler over one sample T, unknown v := ẋp = (xp_k - xp_{k-1}) / T:

    f(v) = (kp T + kd) v + kp (xp_{k-1} - x̂q) - kd ẋq                (coupling force, increasing)
    s(v) = ẋd + λ (xd - xp_{k-1}) - (1 + λT) v                        (sliding variable, decreasing)

and the inclusion reads f(v) ∈ σ SGN(s(v)). As f increases and s decreases strictly in v, it has
exactly one solution: let v* = (ẋd + λ (xd - xp_{k-1})) / (1 + λT) be the velocity that puts the
proxy on the sliding surface (s(v*) = 0) and f* = f(v*). If |f*| ≤ σ, v = v* and f = f* (the SGN
set contains f*/σ). Otherwise the proxy cannot reach the surface: f = σ sign(f*) and v solves
f(v) = f, which lies on the same side of v* as f* and so has sign(s(v)) = sign(f*), as required. So

    f = min(max(f*, -σ), σ),   v = (f - kp (xp_{k-1} - x̂q) + kd ẋq) / (kp T + kd),
    xp_k = xp_{k-1} + T v.

By construction f = kp (xp_k - x̂q) + kd (ẋp - ẋq) (Eq. 34 rearranged), so σ sgn(ψ) in Eq. 35 is
this coupling force, and the regulator voltage is

    u = (1/b0) [ -x̂3 + λ (ẋd - x̂2) + ẍd + f ],   clamped to [0, 10] V.

Behaviour: for small errors (|f*| ≤ σ) the proxy rides the sliding surface (xp → xd at rate λ) and
the joint sees the PD coupling; with a perfect observer the error e = xd - x obeys
ë + (kd + λ) ė + kp e = 0 when xp = xd, i.e. ωn = sqrt(kp), 2ζωn = kd + λ. For large errors f
saturates at ±σ, the proxy lags the sliding surface and returns to it overdamped, without
overshoot. The voltage is continuous in the state: no chattering.

Measured on the nominal test plant (tests/plant.py, 200 Hz): max error 1.3 N (shoulder) and
0.6 N (elbow) on the 260 N quintic of Eq. 38; with the bandwidth-form LESO (``omega_o``) the loop
is stable up to ωo = 160 rad/s and oscillates from 180 rad/s (ωo T ≈ 0.9).

Order within a sample: LESO update with the current measurement and the voltage applied over the
past sample, then the proxy, then u. On the first sample after ``reset()`` the LESO starts at
(y, 0, 0) and the proxy at xd.
"""

from __future__ import annotations

import math
from typing import ClassVar

from pydantic import Field

from upes_twin.control.controller import VOLTAGE_MAX_V, VOLTAGE_MIN_V
from upes_twin_controllers.leso import (
    B0_FIELD,
    BETA1_FIELD,
    BETA2_FIELD,
    BETA3_FIELD,
    OMEGA_O_FIELD,
    TABLE3_LESO,
    Leso,
    LesoGains,
    describe_poles,
    observer_gains,
)


class IpsmcLeso:
    """Improved proxy-based sliding mode control with a LESO (Chu et al. 2022, Eqs. 29-35)."""

    class Params(LesoGains):
        """IPSMC-LESO gains (Table 3)."""

        kp: float = Field(gt=0, description="PD-coupling stiffness kp [1/s^2]; Table 3")
        kd: float = Field(gt=0, description="PD-coupling damping kd [1/s]; Table 3")
        lam: float = Field(gt=0, description="sliding-surface slope λn [1/s]; Table 3")
        sigma: float = Field(gt=0, description="switching bound σ [N/s^2]; Table 3")
        b0: float = Field(**B0_FIELD)
        beta1: float = Field(**BETA1_FIELD)
        beta2: float = Field(**BETA2_FIELD)
        beta3: float = Field(**BETA3_FIELD)
        omega_o: float | None = Field(None, **OMEGA_O_FIELD)

    DEFAULTS: ClassVar = {
        "shoulder": {
            "kp": 270.0,
            "kd": 0.45,
            "lam": 12.0,
            "sigma": 5000.0,
            **TABLE3_LESO["shoulder"],
        },
        "elbow": {"kp": 900.0, "kd": 1.05, "lam": 12.0, "sigma": 5000.0, **TABLE3_LESO["elbow"]},
    }
    SIGNALS: ClassVar = ("x1_hat", "x2_hat", "x3_hat", "proxy", "switching")

    def configure(self, params: Params, dt: float) -> None:
        """Gains from ``params``; precompute the LESO's ZOH matrices and the proxy constants."""
        self.params = params
        self.dt = float(dt)
        self._leso = Leso.from_params(params, dt)
        self._kp = params.kp
        self._kd = params.kd
        self._lam = params.lam
        self._sigma = params.sigma
        self._c = params.kp * dt + params.kd  # df/dv of the coupling force [1/s]
        self._inv_c = 1.0 / self._c
        self._inv_1_lam_t = 1.0 / (1.0 + params.lam * dt)
        self._inv_b0 = 1.0 / params.b0
        self.reset()

    def reset(self) -> None:
        """Forget the observer, the proxy and the last voltage; the next update re-initialises."""
        self._first = True
        self._u = 0.0
        self._xp = 0.0
        self._f = 0.0

    def update(self, t: float, y: float, xd: float, vd: float, ad: float) -> float:
        """Regulator voltage [V] from the measured force y [N] and the reference xd, vd, ad."""
        leso = self._leso
        if self._first:
            self._first = False
            leso.reset(y)
            self._xp = xd
        else:
            leso.update(y, self._u)
        x1 = leso.x1
        x2 = leso.x2
        lam = self._lam
        xp = self._xp
        base = self._kp * (xp - x1) - self._kd * x2
        v = (vd + lam * (xd - xp)) * self._inv_1_lam_t
        f = self._c * v + base
        sigma = self._sigma
        if f > sigma:
            f = sigma
            v = (f - base) * self._inv_c
        elif f < -sigma:
            f = -sigma
            v = (f - base) * self._inv_c
        self._xp = xp + self.dt * v
        self._f = f
        u = (lam * (vd - x2) + ad + f - leso.x3) * self._inv_b0
        # not (u > 0) also maps NaN to 0 V (no pressure) rather than passing it on
        u = VOLTAGE_MIN_V if not u > VOLTAGE_MIN_V else (VOLTAGE_MAX_V if u > VOLTAGE_MAX_V else u)
        self._u = u
        return u

    def signals(self) -> tuple[float, ...]:
        """(x̂1 [N], x̂2 [N/s], x̂3 [N/s^2], proxy xp [N], switching/coupling f [N/s^2])."""
        leso = self._leso
        return (leso.x1, leso.x2, leso.x3, self._xp, self._f)

    @staticmethod
    def describe(params: Params) -> str:
        """LESO poles and the PD coupling's natural frequency and damping."""
        b = observer_gains(params.beta1, params.beta2, params.beta3, params.omega_o)
        wn = math.sqrt(params.kp)
        zeta = (params.kd + params.lam) / (2.0 * wn)
        return (
            f"{describe_poles(*b)}; PD coupling ωn = sqrt(kp) = {wn:.1f} rad/s, "
            f"ζ = (kd + λ)/(2ωn) = {zeta:.2f}; proxy return 1/λ = {1.0 / params.lam:.3f} s; "
            f"|f| ≤ σ = {params.sigma:g} N/s^2 ({params.sigma / params.b0:g} V)"
        )
