"""FESTO DMSP-20 pneumatic muscle: static force law, pressure hysteresis and slow area drift.

Sources: FESTO Fluidic Muscle DMSP/MAS datasheet (DMSP-20: 20 mm inner diameter, 0-6 bar, up to
25 % contraction, 1500 N theoretical force at 6 bar and 0 %; the stroke grows with the pressure,
FESTO FluidSIM component library, "Fluidic muscle"); Chu et al., Actuators 2022, 11, 231,
Table 2 and Eq. 12; Tondu & Lopez, IEEE Control Syst. Mag. 20(2):15-38, 2000 (force law with the
end-effect factor k); Chou & Hannaford, IEEE Trans. Robot. Autom. 12(1):90-102, 1996 (Eq. 12);
Vo-Minh et al., IEEE/ASME Trans. Mechatron. 16(1):177-186, 2011 and Tondu, J. Intell. Mater.
Syst. Struct. 23(3):225-253, 2012 (hysteresis of PMAs).

Units: pressure [Pa, gauge] in every per-sample function (the parameter files use bar), length
[m], force [N], contraction eps = (L0 - L) / L0 [-]. Every law is F = p A(eps) - kappa eps: a
pressure term with the effective area A(eps) = dV/dL (quadratic in eps) and, for the default
``membrane`` law, the membrane's elastic term kappa eps (0 for the others; the default is
``tondu_lopez``). The law is written
once, as the compiled :func:`area_and_slope` and :func:`pull_force` that the twin's per-sample
kernel and the safety supervisor call (:mod:`upes_twin.plant.drivetrain`); the array methods of
:class:`Pma` broadcast over the joints by calling them element-wise (they allocate: set-up and
test oracle, not the hot path).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, Field

from upes_twin.errors import ConfigError
from upes_twin.joints import JOINTS, joint_kind
from upes_twin.plant.jit import kernel
from upes_twin.strict import STRICT
from upes_twin.units import PA_PER_BAR

FArray = NDArray[np.float64]


def rest_area_m2(inner_diameter_m: float) -> float:
    """Cross-section pi D0^2 / 4 [m^2] of a muscle of inner diameter D0 [m] at rest."""
    return math.pi * inner_diameter_m**2 / 4.0


class PmaParams(BaseModel):
    """FESTO DMSP-20 pneumatic muscle: geometry, datasheet rating and the static force law."""

    model_config = STRICT
    law: Literal["tondu_lopez", "membrane", "chou_hannaford"] = Field(
        "tondu_lopez",
        description="static force law [-]: 'tondu_lopez' (with end-effect factor k), 'membrane' "
        "(ideal braid at the 20 mm diameter plus the membrane's elastic term: the stroke grows "
        "with the pressure) or 'chou_hannaford' (the paper's Eq. 12); all calibrated to the same "
        "two datasheet points; source: Tondu & Lopez 2000, IEEE CSM 20(2); Chou & Hannaford "
        "1996, IEEE TRA 12(1); docs/modeling.md, The PMA force law (why membrane is not yet the "
        "default)",
    )
    inner_diameter_m: float = Field(
        0.020,
        gt=0,
        le=0.1,
        description="inner diameter D0 of the muscle at rest [m]; source: FESTO DMSP-20 "
        "datasheet, paper Table 2 (20 mm)",
    )
    max_contraction: float = Field(
        0.25,
        gt=0,
        lt=1,
        description="contraction at which the force drops to zero at rated pressure [-]; source: "
        "FESTO DMSP datasheet, paper Sec. 2 (25 % of the length)",
    )
    rated_force_n: float = Field(
        1500.0,
        gt=0,
        le=10000,
        description="theoretical force at rated pressure and 0 % contraction [N]; source: FESTO "
        "DMSP-20 datasheet (1500 N at 6 bar)",
    )
    rated_pressure_bar: float = Field(
        6.0,
        gt=0,
        le=10,
        description="rated (maximum operating) gauge pressure [bar]; source: FESTO DMSP-20 "
        "datasheet, paper Table 2 (0-6 bar)",
    )
    shoulder_length_m: float = Field(
        0.310,
        gt=0,
        le=2,
        description="rest length L0 of the shoulder PMAs [m]; source: paper Table 2 (DMSP-20-310N)",
    )
    elbow_length_m: float = Field(
        0.400,
        gt=0,
        le=2,
        description="rest length L0 of the elbow PMAs [m]; source: paper Table 2 (DMSP-20-400N)",
    )


class HysteresisParams(BaseModel):
    """Prandtl-Ishlinskii hysteresis on the pressure that the PMA's fibre net feels."""

    model_config = STRICT
    enabled: bool = Field(
        True,
        description="apply the pressure hysteresis [-] (false: identity); source: model choice",
    )
    half_width_bar: float = Field(
        0.05,
        ge=0,
        le=1,
        description="half the largest inflation/deflation gap of the felt pressure [bar]; "
        "0.05 bar gives a force gap of 0.1 bar x A = 25 N (1.7 % of the 1500 N rating) at 0 % "
        "and 14 N at 10 % contraction; source: assumption, order of magnitude of the "
        "few-percent force hysteresis reported for PMAs (Vo-Minh et al. 2011, IEEE/ASME TMech "
        "16(1); Tondu 2012 review), lower end because the DMSP fibres are embedded in the "
        "membrane (no braid-on-bladder sliding)",
    )
    plays: int = Field(
        4,
        ge=1,
        le=32,
        description="number of play operators of the Prandtl-Ishlinskii model [-]; source: model "
        "choice, a few plays give the rounded loops measured on PMAs (Lin et al., Mechatronics 28, "
        "2015)",
    )


class DriftParams(BaseModel):
    """Slow sinusoidal variation of the effective area (membrane temperature, creep)."""

    model_config = STRICT
    enabled: bool = Field(
        True, description="apply the slow area drift [-] (false: factor 1); source: model choice"
    )
    relative_amplitude: float = Field(
        0.03,
        ge=0,
        lt=1,
        description="relative amplitude of the effective-area factor 1 + a sin(...) [-]; "
        "source: assumption, a few percent force change with membrane temperature and rubber "
        "creep over minutes of cycling (Tondu 2012 review); not measured on the DMSP-20",
    )
    period_s: float = Field(
        120.0,
        gt=0,
        le=1e6,
        description="period of the drift [s]; source: assumption, minutes-scale thermal time "
        "constant of the muscle; long against the 10 s trajectories of the paper",
    )


def rest_lengths_m(params: PmaParams, joints: Sequence[str] = JOINTS) -> FArray:
    """Rest length L0 [m] of each joint's PMA, in the order of ``joints``."""
    lengths = {"shoulder": params.shoulder_length_m, "elbow": params.elbow_length_m}
    return np.array([lengths[joint_kind(name)] for name in joints], dtype=float)


class Pma(Protocol):
    """A static PMA force law F = p A(eps) - kappa eps; arrays broadcast with the rest lengths."""

    law: str

    @property
    def quadratic(self) -> FArray:
        """(alpha, beta, gamma, kappa) per rest length, (n, 4): A(e) = alpha (e - beta)^2 - gamma
        [m^2] and the elastic term kappa [N] (0 without one)."""
        ...

    def effective_area_m2(self, eps: ArrayLike) -> FArray:
        """Effective area A(eps) = dF/dp [m^2] at contraction eps [-] (clipped to the range)."""
        ...

    def d_effective_area_d_eps(self, eps: ArrayLike) -> FArray:
        """Slope dA/deps [m^2]; 0 outside [0, max_contraction) and where A is 0."""
        ...

    def force_n(self, p_pa: ArrayLike, eps: ArrayLike) -> FArray:
        """Pull force [N] at gauge pressure p [Pa] and contraction eps [-]; never negative."""
        ...

    def free_contraction(self, p_pa: float) -> float:
        """Contraction [-] at which the pull at gauge pressure p [Pa] falls to zero (the stroke)."""
        ...


class _PmaBase:
    """The array methods of every law, element-wise through the compiled kernels."""

    law = ""
    #: Elastic term kappa [N]: the membrane's pull -kappa eps (0: none).
    kappa_n = 0.0

    def __init__(self, params: PmaParams, rest_length_m: ArrayLike) -> None:
        self.params = params
        #: Rest length L0 [m], scalar or one per joint (broadcast against eps).
        self.rest_length_m: FArray = np.array(rest_length_m, dtype=float)
        if not np.all(np.isfinite(self.rest_length_m)) or np.any(self.rest_length_m <= 0):
            raise ConfigError(f"PMA rest length must be finite and > 0 m (got {rest_length_m!r})")
        self._rows = np.arange(self.rest_length_m.size).reshape(self.rest_length_m.shape)
        self._coef: FArray | None = None

    def _quadratic(self) -> tuple[FArray, FArray, FArray]:
        """Coefficients (alpha, beta, gamma) of A(e) = alpha (e - beta)^2 - gamma per joint."""
        raise NotImplementedError

    @property
    def quadratic(self) -> FArray:
        """(alpha, beta, gamma, kappa) per rest length, (n, 4): A(e) = alpha (e - beta)^2 - gamma
        [m^2], F = p A(e) - kappa e with kappa [N].

        Every law is quadratic in the contraction; this form is what the compiled per-sample
        :func:`area_and_slope` and :func:`pull_force` evaluate.
        """
        if self._coef is None:
            n = self.rest_length_m.size
            cols = [*self._quadratic(), np.array(self.kappa_n)]
            self._coef = np.column_stack([np.broadcast_to(c, (n,)) for c in cols])
        return self._coef

    def _each(self, p_pa: ArrayLike, eps: ArrayLike) -> tuple[FArray, FArray, FArray]:
        """A [m^2], dA/deps [m^2] and F [N] at (p [Pa], eps [-]) broadcast with the rest lengths."""
        p, e, rows = np.broadcast_arrays(
            np.asarray(p_pa, dtype=float), np.asarray(eps, dtype=float), self._rows
        )
        area, slope, force = np.empty(e.shape), np.empty(e.shape), np.empty(e.shape)
        pull_forces(
            self.quadratic,
            self.params.max_contraction,
            p.ravel(),
            e.ravel(),
            rows.ravel(),
            area.reshape(-1),
            slope.reshape(-1),
            force.reshape(-1),
        )
        return area, slope, force

    def area_and_slope(self, eps: ArrayLike) -> tuple[FArray, FArray]:
        """A(eps) [m^2] and dA/deps [m^2] at contraction eps [-], shaped like eps broadcast with
        the rest lengths; each element is :func:`area_and_slope`."""
        area, slope, _ = self._each(0.0, eps)
        return area, slope

    def effective_area_m2(self, eps: ArrayLike) -> FArray:
        """Effective area A(eps) = dF/dp [m^2]; eps [-] clipped to [0, max_contraction], A >= 0."""
        return self.area_and_slope(eps)[0]

    def d_effective_area_d_eps(self, eps: ArrayLike) -> FArray:
        """Slope dA/deps [m^2] (negative inside the range); 0 outside [0, max_contraction) and
        where A is 0. Test oracle (the twin takes the slope from the compiled kernel)."""
        return self.area_and_slope(eps)[1]

    def force_n(self, p_pa: ArrayLike, eps: ArrayLike) -> FArray:
        """Pull force [N] = max(max(p, 0) A(eps) - kappa eps, 0) at gauge pressure p [Pa] and
        contraction eps [-]; each element is :func:`pull_force`.

        Test oracle: in the twin MuJoCo applies it through the actuator's affine gain and bias.
        """
        return self._each(p_pa, eps)[2]

    def free_contraction(self, p_pa: float) -> float:
        """Contraction [-] at which the pull at gauge pressure p [Pa] falls to zero (the stroke).

        Of the first rest length; bisection on the monotone law (set-up and tests only).
        """
        lo, hi = 0.0, float(self.params.max_contraction)
        if float(self.force_n(p_pa, 0.0).flat[0]) <= 0.0:
            return 0.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if float(self.force_n(p_pa, mid).flat[0]) > 0.0 else (lo, mid)
        return 0.5 * (lo + hi)


class TonduLopezPma(_PmaBase):
    """Tondu-Lopez law F = (pi D0^2 / 4) p [a (1 - k eps)^2 - b], a = 3/tan^2 a0, b = 1/sin^2 a0.

    The braid angle a0 and the end-effect factor k are solved from the two datasheet points:
    F(p_rated, 0) = F_rated gives a - b = F_rated / (pi D0^2/4 p_rated), i.e. 2/sin^2 a0 - 3, so
    a0 = 25.3 deg for the DMSP-20; F(p_rated, eps_max) = 0 gives a (1 - k eps_max)^2 = b, i.e.
    k = (1 - sqrt(b / a)) / eps_max = 1.45. The law does not depend on the rest length.
    """

    law = "tondu_lopez"

    def __init__(self, params: PmaParams, rest_length_m: ArrayLike) -> None:
        super().__init__(params, rest_length_m)
        area0 = rest_area_m2(params.inner_diameter_m)
        a_minus_b = params.rated_force_n / (area0 * params.rated_pressure_bar * PA_PER_BAR)
        sin2 = 2.0 / (a_minus_b + 3.0)
        a = 3.0 * (1.0 - sin2) / sin2
        b = 1.0 / sin2
        #: Rest area pi D0^2 / 4 [m^2].
        self.area0_m2 = area0
        #: Braid angle at rest [rad] (calibrated).
        self.alpha0_rad = math.asin(math.sqrt(sin2))
        #: Tondu-Lopez coefficients a, b [-] and end-effect factor k [-] (calibrated).
        self.a, self.b = a, b
        self.k = (1.0 - math.sqrt(b / a)) / params.max_contraction
        # A(e) = c2 (e - e1)^2 - c0 with e1 = 1/k.
        self._c2 = area0 * a * self.k**2
        self._c0 = area0 * b
        self._e1 = 1.0 / self.k

    def _quadratic(self) -> tuple[FArray, FArray, FArray]:
        return (np.array(self._c2), np.array(self._e1), np.array(self._c0))


class ChouHannafordPma(_PmaBase):
    """Chou-Hannaford law, the paper's Eq. 12: F = p (3 L^2 - l^2) / (4 pi n^2), L = L0 (1 - eps).

    Fibre length l and turns n are solved per rest length from the datasheet points: F = 0 at
    eps_max gives l = sqrt(3) (1 - eps_max) L0; F_rated at 0 % gives
    n^2 = (3 L0^2 - l^2) p_rated / (4 pi F_rated) (n = 2.00 for 310 mm, 2.59 for 400 mm). In eps
    the area is then the same for both lengths. The fitted geometry is not the DMSP-20's: its rest
    diameter D0 = sqrt(l^2 - L0^2) / (pi n) comes out 40.8 mm (braid angle 39.7 deg) instead of
    20 mm, because the ideal cylinder model cannot match 1500 N and 25 % with a 20 mm muscle
    (see :attr:`rest_diameter_m`).
    """

    law = "chou_hannaford"

    def __init__(self, params: PmaParams, rest_length_m: ArrayLike) -> None:
        super().__init__(params, rest_length_m)
        length0 = self.rest_length_m
        fibre = math.sqrt(3.0) * (1.0 - params.max_contraction) * length0
        area_rated = params.rated_force_n / (params.rated_pressure_bar * PA_PER_BAR)
        turns2 = (3.0 * length0**2 - fibre**2) / (4.0 * math.pi * area_rated)
        #: Fibre length l [m] and number of turns n [-] (calibrated, per rest length).
        self.fibre_length_m: FArray = fibre
        self.turns: FArray = np.sqrt(turns2)
        #: Rest diameter implied by the fitted geometry [m] (about 2x the real 20 mm).
        self.rest_diameter_m: FArray = np.sqrt(fibre**2 - length0**2) / (math.pi * self.turns)
        # A(e) = c3 (1 - e)^2 - cl with c3 = 3 L0^2 / (4 pi n^2), cl = l^2 / (4 pi n^2).
        self._c3: FArray = 3.0 * length0**2 / (4.0 * math.pi * turns2)
        self._cl: FArray = fibre**2 / (4.0 * math.pi * turns2)

    def _quadratic(self) -> tuple[FArray, FArray, FArray]:
        return (np.asarray(self._c3), np.ones_like(self._c3), np.asarray(self._cl))


def datasheet_points(params: PmaParams) -> tuple[tuple[float, float, float], ...]:
    """The DMSP-20 datasheet points (p [bar], eps [-], F [N]) that calibrate the membrane law.

    The rated force at 6 bar and 0 % and the 25 % stroke at 6 bar (FESTO DMSP datasheet; paper
    Table 2 and Sec. 2). The datasheet's force-contraction curves at lower pressures were not
    available as numbers; :func:`fit_membrane` takes any further points (any pressures).
    """
    p = params.rated_pressure_bar
    return ((p, 0.0, params.rated_force_n), (p, params.max_contraction, 0.0))


def fit_membrane(
    points: Sequence[tuple[float, float, float]], inner_diameter_m: float
) -> tuple[float, float]:
    """Braid angle alpha0 [rad] and elastic term kappa [N] of the membrane law, least squares.

    F = A0 p [a (1 - e)^2 - b] - kappa e with A0 = pi D0^2 / 4, a = 3 / tan^2 alpha0 and
    b = 1 / sin^2 alpha0 = 1 + a / 3 is linear in (b, kappa):
    F + 3 A0 p (1 - e)^2 = b A0 p [3 (1 - e)^2 - 1] - kappa e. Points (p [bar], e [-], F [N]);
    two points determine both exactly. ConfigError when the points do not determine them or give
    no braid angle (b <= 1) or a pushing membrane (kappa < 0).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    area0 = rest_area_m2(inner_diameter_m)
    p, e, force = pts[:, 0] * PA_PER_BAR, pts[:, 1], pts[:, 2]
    design = np.column_stack([area0 * p * (3.0 * (1.0 - e) ** 2 - 1.0), -e])
    target = force + 3.0 * area0 * p * (1.0 - e) ** 2
    if pts.shape[0] < 2 or np.linalg.matrix_rank(design) < 2:
        raise ConfigError("membrane law: the datasheet points must determine alpha0 and kappa")
    (b, kappa), *_ = np.linalg.lstsq(design, target, rcond=None)
    if not (b > 1.0 and kappa >= 0.0):
        raise ConfigError(f"membrane law: the points give b = {b:.3g}, kappa = {kappa:.3g} N")
    return math.asin(math.sqrt(1.0 / b)), float(kappa)


class MembranePma(_PmaBase):
    """``law = "membrane"``: ideal braid at the DMSP-20's geometry plus the membrane's elastic term,
    F = (pi D0^2 / 4) p [a (1 - eps)^2 - b] - kappa eps, a = 3 / tan^2 a0, b = 1 / sin^2 a0.

    The pressure term is Chou and Hannaford's cylinder (OpenSim's McKibbenActuator,
    P (3 L^2 - B^2) / (4 pi N^2)) at the real 20 mm diameter, i.e. Tondu-Lopez with k = 1; the
    elastic term is the pull the stretched rubber membrane takes from it, which grows with the
    contraction and not with the pressure, so the stroke (the contraction at zero force) grows
    with the pressure, as the datasheet's force-contraction curves show. a0 and kappa are fitted
    to :func:`datasheet_points` by :func:`fit_membrane`: a0 = 25.3 deg (as for Tondu-Lopez) and
    kappa = 1568 N; the stroke is then 10.5 % at 1 bar, 19.5 % at 3 bar and 25 % at 6 bar. The
    law does not depend on the rest length.
    """

    law = "membrane"

    def __init__(self, params: PmaParams, rest_length_m: ArrayLike) -> None:
        super().__init__(params, rest_length_m)
        alpha0, kappa = fit_membrane(datasheet_points(params), params.inner_diameter_m)
        #: Rest area pi D0^2 / 4 [m^2].
        self.area0_m2 = rest_area_m2(params.inner_diameter_m)
        #: Braid angle at rest [rad] and elastic term [N] (fitted).
        self.alpha0_rad = alpha0
        self.kappa_n = kappa
        #: Coefficients a, b [-] of the ideal braid.
        self.b = 1.0 / math.sin(alpha0) ** 2
        self.a = 3.0 * (self.b - 1.0)

    def _quadratic(self) -> tuple[FArray, FArray, FArray]:
        return (np.array(self.area0_m2 * self.a), np.array(1.0), np.array(self.area0_m2 * self.b))


def make_pma(params: PmaParams, rest_length_m: ArrayLike) -> Pma:
    """The force law selected by ``params.law`` for rest length(s) L0 [m] (scalar or (n,))."""
    if params.law == "membrane":
        return MembranePma(params, rest_length_m)
    if params.law == "tondu_lopez":
        return TonduLopezPma(params, rest_length_m)
    return ChouHannafordPma(params, rest_length_m)


class PressureHysteresis:
    """Prandtl-Ishlinskii hysteresis on the pressure [Pa] that the PMA's fibre net feels.

    The felt pressure is a weighted sum of the chamber pressure and of ``plays`` play (backlash)
    operators with radii r_i = i R / N, i = 1..N, all weights 1 / (N + 1):

        y_i,k = min(max(y_i,k-1, p_k - r_i), p_k + r_i),   p_felt = (p + sum_i y_i) / (N + 1).

    After a full reversal inflation and deflation differ by sum_i 2 r_i / (N + 1) = R, so R is twice
    ``half_width_bar``. Unlike a single play (a dead band of 2 r at every reversal) the loop has a
    finite slope right after a reversal and rounds off as the plays saturate, the shape measured on
    PMAs (Lin et al., Mechatronics 28, 2015; Vo-Minh et al. 2011). Near zero each band is narrowed
    to [max(p - r, 0), p + min(p, r)] so that an empty muscle pulls nothing.

    ``apply`` takes the pressures of m successive samples, shape (m, n), and keeps the state
    between calls. The operator is rate independent: applied at the control rate it is exact as
    long as the pressure is monotone within a sample.
    """

    def __init__(self, params: HysteresisParams, n: int) -> None:
        self.params = params
        self.n = int(n)
        plays = params.plays if params.enabled else 0  # no plays: the identity
        radius = 2.0 * params.half_width_bar * PA_PER_BAR
        #: Play radii r_i [Pa] (empty when disabled).
        self.radii_pa: FArray = np.array([i * radius / plays for i in range(1, plays + 1)])
        #: Play outputs y_i [Pa] per joint, (n, plays), and the felt pressure after the latest
        #: sample [Pa] per joint, (n,); both updated in place.
        self.plays_pa: FArray = np.zeros((self.n, plays))
        self.felt_pa: FArray = np.zeros(self.n)

    def reset(self, p0: ArrayLike = 0.0) -> None:
        """Start from felt pressure p0 [Pa] (scalar or (n,)), e.g. the regulator's pressure."""
        self.felt_pa[:] = np.broadcast_to(np.asarray(p0, dtype=float), (self.n,))
        self.plays_pa[:] = self.felt_pa[:, None]

    def apply(self, p_sub: FArray, out: FArray) -> FArray:
        """Felt pressures [Pa] (m, n) into ``out`` for chamber pressures p_sub [Pa] (m, n)."""
        y, radii, felt = self.plays_pa, self.radii_pa, self.felt_pa
        for p, out_k in zip(np.asarray(p_sub, dtype=float), out, strict=True):
            for j in range(self.n):
                felt[j] = felt_pressure(y[j], radii, p[j])
            out_k[:] = felt
        return out


@kernel
def felt_pressure(plays_pa: FArray, radii_pa: FArray, p: float) -> float:
    """One joint's felt pressure [Pa] at chamber pressure p [Pa]; its plays updated in place.

    Each play y_i is clamped into its band [p - r_i, p + r_i], narrowed near zero to
    [max(p - r_i, 0), p + min(p, r_i)]; the result is (p + sum_i y_i) / (N + 1).
    """
    total = p
    for i in range(radii_pa.shape[0]):
        r = radii_pa[i]
        lo, hi = (p - r, p + r) if p > r else (0.0, 2.0 * p)
        y = plays_pa[i]
        y = lo if y < lo else (hi if y > hi else y)
        plays_pa[i] = y
        total += y
    return total / (radii_pa.shape[0] + 1)


@kernel
def area_and_slope(
    alpha: float, beta: float, gamma: float, emax: float, e: float
) -> tuple[float, float]:
    """Effective area A [m^2] and dA/deps [m^2] of A(e) = alpha (e - beta)^2 - gamma at e [-].

    e is clipped to [0, emax] and A >= 0: a PMA pulls, it never pushes. The slope is the one
    on the side where A is held: 0 for e < 0 (A held at A(0)), for e >= emax (A held at
    A(emax) = 0, the datasheet's 25 % limit) and wherever A is 0. At e = emax the interior
    slope 2 alpha (emax - beta) < 0 would be the left derivative only: the twin linearises the
    force about the latest contraction, and with it any further contraction would give a
    negative (pushing) force, which the zero-force side beyond the limit does not have.
    """
    inside = 0.0 <= e < emax
    e = 0.0 if e < 0.0 else (emax if e > emax else e)
    d = e - beta
    area = alpha * (d * d) - gamma  # not d**2: NumPy's scalar power is pow(), off by 1 ulp at times
    if area <= 0.0:
        return 0.0, 0.0
    return area, (2.0 * alpha * (e - beta) if inside else 0.0)


@kernel
def pull_force(
    alpha: float, beta: float, gamma: float, kappa: float, emax: float, p: float, e: float
) -> float:
    """Pull force [N] max(max(p, 0) A(e) - kappa e, 0) at gauge pressure p [Pa], contraction e [-].

    A(e) [m^2] as :func:`area_and_slope`; the elastic term kappa e [N] is linear in e over the
    whole range (beyond 0 % the stretched membrane pulls). A PMA never pushes.
    """
    area, _ = area_and_slope(alpha, beta, gamma, emax, e)
    force = (p if p > 0.0 else 0.0) * area - kappa * e
    return force if force > 0.0 else 0.0


@kernel
def pull_forces(
    quadratic: FArray,
    emax: float,
    p: FArray,
    eps: FArray,
    rows: NDArray[np.int64],
    area: FArray,
    slope: FArray,
    force: FArray,
) -> None:
    """:func:`area_and_slope` and :func:`pull_force` element-wise: p [Pa] and eps [-] (m,) with
    the row of ``quadratic`` (n, 4) each uses; A [m^2], dA/deps [m^2] and F [N] into ``area``,
    ``slope`` and ``force`` (m,)."""
    for i in range(eps.shape[0]):
        q = quadratic[rows[i]]
        area[i], slope[i] = area_and_slope(q[0], q[1], q[2], emax, eps[i])
        force[i] = pull_force(q[0], q[1], q[2], q[3], emax, p[i], eps[i])


@kernel
def drift_factor(amplitude: float, omega_rad_s: float, t: float, phase_rad: float) -> float:
    """Effective-area factor 1 + a sin(omega t + phi) [-] at time t [s]."""
    return 1.0 + amplitude * math.sin(omega_rad_s * t + phase_rad)


class AreaDrift:
    """Slow time variation of the effective area: factor(t) = 1 + a sin(2 pi t / T + phi_j).

    One random phase phi_j per joint, drawn from the run's generator at construction; the
    amplitude a is 0 when the drift is disabled.
    """

    def __init__(self, params: DriftParams, rng: np.random.Generator, n: int) -> None:
        self.params = params
        self.n = int(n)
        #: Phase of each joint's drift [rad].
        self.phase_rad: FArray = rng.uniform(0.0, 2.0 * math.pi, self.n)
        #: Angular frequency 2 pi / T [rad/s] and amplitude a [-] (0 when disabled).
        self.omega_rad_s = 2.0 * math.pi / params.period_s
        self.amplitude = params.relative_amplitude if params.enabled else 0.0

    def factor(self, t: float, out: FArray) -> FArray:
        """Area factor [-] at time t [s] into ``out`` (n,); 1 when disabled."""
        for j in range(self.n):
            out[j] = drift_factor(self.amplitude, self.omega_rad_s, t, self.phase_rad[j])
        return out
