"""FESTO VPPM-6L proportional-pressure regulator (0-10 V -> 0-6 bar) with the PMA chamber filling.

Sources: FESTO VPPM-6L-L-1-G18-0L6H datasheet (0-10 V set point, 0-6 bar output; paper Table 2);
Chu et al., Actuators 2022, 11, 231, Eq. 13 (second-order voltage-to-pressure lag) and Table 3
(b0 = 1000 N/(V s^2), which fixes the natural frequency; docs/modeling.md, "Units of the
controller state" and "The regulator (Eq. 13)").

Model, per joint: p'' + 2 zeta wn p' + wn^2 p = wn^2 K u, p the PMA chamber pressure [Pa, gauge],
u the set-point voltage [V] held over a control sample, K the static gain [Pa/V]. The paper's
Eq. 13 writes K wn in the numerator, whose DC gain K / wn would contradict the datasheet
(10 V -> 6 bar in steady state for K = 0.6 bar/V); we read K as the static gain and use the
unity-DC-gain form wn^2 K. With dF/du = K A(eps) this gives the paper's b0 = wn^2 dF/du.
The lag lumps the valve's pressure loop and the filling of the muscle chamber.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field

from upes_twin.errors import ConfigError
from upes_twin.joints import JOINTS, joint_index
from upes_twin.plant.jit import kernel
from upes_twin.units import PA_PER_BAR

#: Set-point input range of the VPPM [V]: 0-10 V (FESTO VPPM-6L-L-1-G18-0L6H datasheet, paper
#: Table 2). Controllers clamp their output to it (they import it through
#: :mod:`upes_twin.control.controller`); :func:`advance_joint` clamps what it is given.
VOLTAGE_MIN_V = 0.0
VOLTAGE_MAX_V = 10.0
_STRICT = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

FArray = NDArray[np.float64]


class RegulatorParams(BaseModel):
    """FESTO VPPM-6L proportional-pressure regulator plus PMA chamber: a second-order lag."""

    model_config = _STRICT
    gain_bar_per_v: float = Field(
        0.6,
        gt=0,
        le=2,
        description="static gain K of the set point [bar/V]; source: FESTO VPPM-6L-...-0L6H "
        "datasheet, paper Table 2 (0-10 V -> 0-6 bar)",
    )
    omega_n_rad_s: float = Field(
        3.5,
        gt=0,
        le=1000,
        description="natural frequency wn of valve plus chamber filling [rad/s]; source: "
        "calibration: b0 = wn^2 dF/du = 1000 N/(V s^2) of paper Table 3 with dF/du = 0.6 bar/V x "
        "1.37e-3 m^2 = 82 N/V (PMA effective area at 10 % contraction); docs/modeling.md, Units "
        "of the controller state",
    )
    zeta: float = Field(
        0.8,
        gt=0,
        le=10,
        description="damping ratio of the lag [-]; source: assumption: well-damped second-order "
        "lag (the paper gives no value; a one-joint check showed Table 3 works for 0.5-1.0)",
    )
    max_pressure_bar: float = Field(
        6.0,
        gt=0,
        le=10,
        description="highest output pressure [bar, gauge]; source: FESTO VPPM-6L-...-0L6H "
        "datasheet (0-6 bar), equal to the DMSP-20's rating",
    )
    supply_pressure_bar: float = Field(
        6.3,
        gt=0,
        le=16,
        description="supply (inlet) pressure [bar, gauge]; the output is clamped to "
        "min(max_pressure, supply); source: assumption: compressor line slightly above the 6 bar "
        "output (the VPPM cannot regulate above its inlet); the paper does not state it",
    )


@kernel
def first_bad_voltage(u: FArray) -> int:
    """Index of the first NaN or infinite voltage in u [V], or -1 when all are finite."""
    for j in range(u.shape[0]):
        if not -1e300 < u[j] < 1e300:  # NaN and +-inf fail both comparisons or one
            return j
    return -1


@kernel
def advance_joint(
    p: float, v: float, upper: float, u: float, a: FArray, n_substeps: int
) -> tuple[float, float]:
    """One joint's pressure p [Pa] and rate v [Pa/s] after holding u [V] for ``n_substeps``.

    u is clamped to 0-10 V; ``a`` is the one-substep transition (a00, a01, b0, a10, a11, b1) of
    (p, p') <- (p, p', u); after each substep p is clamped to [0, upper] with its rate zeroed.
    """
    u = VOLTAGE_MAX_V if u > VOLTAGE_MAX_V else (VOLTAGE_MIN_V if u < VOLTAGE_MIN_V else u)
    for _ in range(n_substeps):
        p, v = a[0] * p + a[1] * v + a[2] * u, a[3] * p + a[4] * v + a[5] * u
        if p > upper:
            p, v = upper, 0.0
        elif p < 0.0:
            p, v = 0.0, 0.0
    return p, v


class Regulator:
    """The regulators of n joints, stepped exactly (zero-order hold) over the physics substeps.

    ``advance(u_v, out)`` holds the voltages u [V] (n,) for ``n_substeps`` steps of
    ``dt_physics_s`` and writes the chamber pressure [Pa, gauge] at the end of each substep into
    ``out`` (n_substeps, n). The one-substep transition comes once from expm of the augmented
    system; at each substep the pressure is clamped to [0, min(max_pressure, supply)] and its rate
    zeroed where clamped. The state lives in arrays that the twin's compiled per-sample kernel
    advances in place (:mod:`upes_twin.plant.drivetrain`), with the same :func:`advance_joint`.
    """

    def __init__(
        self, params: RegulatorParams, dt_physics_s: float, n_substeps: int, n_joints: int
    ) -> None:
        import scipy.linalg  # here, not at import: `upes-twin list` needs no scipy

        if not (math.isfinite(dt_physics_s) and dt_physics_s > 0):
            raise ConfigError(
                f"regulator: dt_physics_s must be finite and > 0 (got {dt_physics_s})"
            )
        if int(n_substeps) != n_substeps or n_substeps < 1:
            raise ConfigError(
                f"regulator: n_substeps must be a whole number >= 1 (got {n_substeps})"
            )
        if int(n_joints) != n_joints or n_joints < 1:
            raise ConfigError(f"regulator: n_joints must be a whole number >= 1 (got {n_joints})")
        self.params = params
        self.dt_physics_s = float(dt_physics_s)
        self.n_substeps = int(n_substeps)
        self.n_joints = n = int(n_joints)
        wn, zeta = params.omega_n_rad_s, params.zeta
        #: Static gain K [Pa/V].
        self.gain_pa_per_v = params.gain_bar_per_v * PA_PER_BAR
        # Augmented state z = (p, p', u) with u' = 0: z' = M z.
        aug = np.array(
            [
                [0.0, 1.0, 0.0],
                [-(wn**2), -2.0 * zeta * wn, wn**2 * self.gain_pa_per_v],
                [0.0, 0.0, 0.0],
            ]
        )
        step = scipy.linalg.expm(aug * self.dt_physics_s)
        #: One-substep transition (a00, a01, b0, a10, a11, b1) of (p, p') <- (p, p', u).
        self.transition: FArray = np.ascontiguousarray(step[:2].ravel())
        #: Chamber pressure [Pa, gauge] and its rate [Pa/s] per joint (advanced in place).
        self.p_pa: FArray = np.zeros(n)
        self.rate_pa_s: FArray = np.zeros(n)
        self._supply_pa = np.full(n, params.supply_pressure_bar * PA_PER_BAR)
        #: Highest pressure each regulator can deliver, min(max_pressure, supply) [Pa, gauge].
        self.upper_pa: FArray = np.zeros(n)
        self._update_bounds()

    # -- state -----------------------------------------------------------------------------
    def reset(self) -> None:
        """Empty chambers at rest: pressure 0 Pa, rate 0."""
        self.p_pa[:] = 0.0
        self.rate_pa_s[:] = 0.0

    @property
    def pressure_pa(self) -> FArray:
        """Current chamber pressure [Pa, gauge] (n,) (a copy)."""
        return self.p_pa.copy()

    @property
    def supply_bar(self) -> FArray:
        """Supply pressure of each regulator [bar, gauge] (a copy)."""
        return self._supply_pa / PA_PER_BAR

    @property
    def supply_pa(self) -> FArray:
        """Supply pressure of each regulator [Pa, gauge] (n,), live: the array that
        :meth:`set_supply_bar` changes in place (read it, do not write it)."""
        return self._supply_pa

    def set_supply_bar(self, p_bar: float, joint: int | str | None = None) -> None:
        """Set the supply pressure [bar, gauge] of one joint (index or name) or of all (None)."""
        if not (math.isfinite(p_bar) and p_bar > 0):
            raise ConfigError(f"supply pressure must be finite and > 0 bar (got {p_bar})")
        if joint is None:
            self._supply_pa[:] = p_bar * PA_PER_BAR
        else:
            j = joint_index(joint) if isinstance(joint, str) else int(joint)
            if not 0 <= j < self.n_joints:
                raise ConfigError(f"joint index {joint} out of range 0-{self.n_joints - 1}")
            self._supply_pa[j] = p_bar * PA_PER_BAR
        self._update_bounds()
        over = self.p_pa > self.upper_pa
        self.p_pa[over] = self.upper_pa[over]
        self.rate_pa_s[over] = 0.0

    def _update_bounds(self) -> None:
        np.minimum(self._supply_pa, self.params.max_pressure_bar * PA_PER_BAR, out=self.upper_pa)

    # -- stepping -----------------------------------------------------------------------------
    def advance(self, u_v: ArrayLike, out: FArray) -> FArray:
        """Hold u [V] (n,) over the substeps; pressures [Pa, gauge] at each substep into out (m, n).

        u is clamped to 0-10 V; NaN or infinite u raises ConfigError naming the joint.
        """
        u = np.asarray(u_v, dtype=float)
        self.check_voltages(u)
        p, v, upper, a = self.p_pa, self.rate_pa_s, self.upper_pa, self.transition
        for row in out:
            for j in range(self.n_joints):
                p[j], v[j] = advance_joint(p[j], v[j], upper[j], u[j], a, 1)
            row[:] = p
        return out

    def check_voltages(self, u: FArray) -> None:
        """ConfigError naming the first joint whose voltage [V] is NaN or infinite."""
        j = first_bad_voltage(u)
        if j < 0:
            return
        name = JOINTS[j] if self.n_joints == len(JOINTS) else f"joint {j}"
        raise ConfigError(f"regulator voltage for {name} is {u[j]}; allowed: finite, 0-10 V")
