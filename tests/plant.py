"""A nominal one-joint plant (regulator lag, PMA area) and reference trajectories for tests.

Regulator (Eq. 13 with the static gain written out): p'' + 2ζωn p' + ωn² p = ωn² K u, with
u [V], p the PMA gauge pressure [Pa], K = 0.6 bar/V (FESTO VPPM 0-10 V -> 0-6 bar), ωn = 3.5 rad/s,
ζ = 0.8. Cable force F = A p with the effective area A = 1.37e-3 m² (PMA near 10 % contraction),
so F/u = A K = 82.2 N/V at steady state and b = ωn² A K = 1007 N/(V s²) ≈ b0 = 1000
(docs/modeling.md, "Units of the controller state"). The joint does not move: this is the
controller engineer's bench, not the twin.

The plant is integrated exactly (zero-order hold, matrix exponential) at 1 kHz; the controller runs
at 200 Hz and its voltage is held over each 5 ms control sample. Optional constant input
disturbance [V] (added to the regulator input) and white measurement noise [N rms] drawn from
``numpy.random.default_rng(seed)``: same seed, same trajectory.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.linalg import expm

from upes_twin.sim.trajectories import quintic_profile

REGULATOR_OMEGA_N_RAD_S = 3.5
REGULATOR_ZETA = 0.8
REGULATOR_GAIN_PA_PER_V = 0.6e5  # 0.6 bar/V
PMA_AREA_M2 = 1.37e-3
FORCE_PER_VOLT_N = PMA_AREA_M2 * REGULATOR_GAIN_PA_PER_V  # 82.2 N/V
PLANT_B_N_PER_V_S2 = REGULATOR_OMEGA_N_RAD_S**2 * FORCE_PER_VOLT_N  # 1007 N/(V s^2)
SIM_DT_S = 1e-3
CONTROL_DT_S = 5e-3

Reference = Callable[[float], tuple[float, float, float]]


def quintic(h: float, tf: float = 10.0, start: float = 0.0, t0: float = 0.0) -> Reference:
    """Eq. 38: from ``start`` to ``h`` [N] in ``tf`` [s] beginning at ``t0`` [s]; (xd, vd, ad).

    The shape is ``upes_twin.sim.trajectories.quintic_profile``, evaluated one sample at a time.
    """
    dh = h - start

    def ref(t: float) -> tuple[float, float, float]:
        s = (t - t0) / tf
        if s <= 0.0:
            return start, 0.0, 0.0
        if s >= 1.0:
            return h, 0.0, 0.0
        shape, rate, acc = quintic_profile(np.array(s))
        return start + dh * float(shape), dh * float(rate) / tf, dh * float(acc) / tf**2

    return ref


def jump(h: float = 260.0, after: float = 100.0, tf: float = 10.0) -> Reference:
    """Eq. 39: the quintic to ``h`` [N] for t < tf, then a step to ``after`` [N]."""
    ramp = quintic(h, tf)

    def ref(t: float) -> tuple[float, float, float]:
        return ramp(t) if t < tf else (after, 0.0, 0.0)

    return ref


def constant(value: float) -> Reference:
    """A constant reference [N]."""
    return lambda t: (value, 0.0, 0.0)


class Plant:
    """Second-order regulator lag driving the PMA force; state (force [N], force rate [N/s])."""

    def __init__(
        self,
        omega_n: float = REGULATOR_OMEGA_N_RAD_S,
        zeta: float = REGULATOR_ZETA,
        force_per_volt: float = FORCE_PER_VOLT_N,
        input_disturbance_v: float = 0.0,
        noise_rms_n: float = 0.0,
        force0: float = 0.0,
    ) -> None:
        self.omega_n = omega_n
        self.zeta = zeta
        self.force_per_volt = force_per_volt
        self.b = omega_n**2 * force_per_volt  # [N/(V s^2)]
        self.input_disturbance_v = input_disturbance_v
        self.noise_rms_n = noise_rms_n
        self.force0 = force0
        a = np.array([[0.0, 1.0], [-(omega_n**2), -2.0 * zeta * omega_n]])
        aug = np.zeros((3, 3))
        aug[:2, :2] = a
        aug[1, 2] = self.b
        e = expm(aug * SIM_DT_S)
        self._phi = tuple(float(v) for v in e[:2, :2].ravel())
        self._gam = (float(e[0, 2]), float(e[1, 2]))
        self.reset()

    def reset(self) -> None:
        """Back to rest at ``force0`` [N] (the regulator holding the matching pressure)."""
        self.force = float(self.force0)
        self.force_rate = 0.0

    def total_disturbance(self, u: float) -> float:
        """x3 = F'' - b0 u [N/s^2] of Eq. 18 at the current state, for voltage u [V], b0 = 1000."""
        acc = (
            -2.0 * self.zeta * self.omega_n * self.force_rate
            - self.omega_n**2 * self.force
            + self.b * (u + self.input_disturbance_v)
        )
        return acc - 1000.0 * u

    def hold(self, u: float, duration: float) -> None:
        """Apply voltage u [V] (plus the input disturbance) for ``duration`` [s] in 1 ms steps."""
        p11, p12, p21, p22 = self._phi
        g1, g2 = self._gam
        w = u + self.input_disturbance_v
        x, v = self.force, self.force_rate
        for _ in range(round(duration / SIM_DT_S)):
            x, v = p11 * x + p12 * v + g1 * w, p21 * x + p22 * v + g2 * w
        self.force, self.force_rate = x, v


def simulate(
    controller, xd_fn: Reference, duration: float, seed: int = 0, plant: Plant | None = None
) -> dict[str, np.ndarray]:
    """Run ``controller`` (configured at dt = 5 ms) on the plant from rest after ``reset()``.

    Returns arrays over the control samples: t [s], y measured force [N], u voltage [V],
    xd [N], force true force [N], force_rate [N/s], x3 true total disturbance [N/s^2] at the
    sample, signals (n x len(SIGNALS)).
    """
    plant = plant if plant is not None else Plant()
    plant.reset()
    controller.reset()
    rng = np.random.default_rng(seed)
    n = int(round(duration / CONTROL_DT_S)) + 1
    out = {k: np.empty(n) for k in ("t", "y", "u", "xd", "force", "force_rate", "x3")}
    sig = np.empty((n, len(controller.SIGNALS)))
    u_prev = 0.0
    for k in range(n):
        t = k * CONTROL_DT_S
        xd, vd, ad = xd_fn(t)
        y = plant.force
        if plant.noise_rms_n > 0.0:
            y += plant.noise_rms_n * float(rng.standard_normal())
        out["x3"][k] = plant.total_disturbance(u_prev)
        u = controller.update(t, y, xd, vd, ad)
        if not (math.isfinite(u) and 0.0 <= u <= 10.0):
            raise AssertionError(f"controller returned {u!r} V at t = {t:g} s")
        out["t"][k], out["y"][k], out["u"][k], out["xd"][k] = t, y, u, xd
        out["force"][k], out["force_rate"][k] = plant.force, plant.force_rate
        sig[k] = controller.signals()
        plant.hold(u, CONTROL_DT_S)
        u_prev = u
    out["signals"] = sig
    return out
