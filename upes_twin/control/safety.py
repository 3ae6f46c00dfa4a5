"""The safety supervisor: per-joint limits, plausibility checks, a watchdog and a protective stop,
between the controllers and the regulators (ISO 13482's protective functions for a wearable
robot: limits on force, speed and range, a protective stop, detection of sensor and
communication faults).

Per control sample, after the controllers and before the regulators, one compiled call
(:func:`supervise`) checks every supervised joint against the sample the controllers just read:

- limits: measured cable force, chamber pressure, joint angle range, joint speed (encoder
  difference) and the controller's voltage rate of change;
- plausibility: the measured force against the PMA law at the measured pressure and contraction
  (beyond an absolute plus relative tolerance for ``implausible_samples`` samples in a row), the
  chamber pressure against the regulator model's response to the set-points (the same count), a
  load cell that holds one code (stuck) either for the run of samples that the chain's noise
  model makes improbable for a live reading (:func:`stuck_run_samples`; at the amplifier's 0 V or
  full scale a clipped live reading repeats, so those samples are no evidence) or for
  ``stuck_samples`` while the PMA law's force moved by more than ``implausible_tol_n`` (what a
  noise-free chain allows), a single-sample outlier that no physical force
  makes (a spike: beyond ``spike_n`` into a sample and back out of it, seen one sample late), an
  encoder that jumps faster than any joint turns;
- a watchdog: a sample that brings no new sequence number (a missed sample) is a communication
  fault.

A trip is latched and named (:data:`REASONS`). The tripped joint's protective stop has two
channels: its safety exhaust valve is de-energised (:mod:`upes_twin.plant.exhaust`: the
regulator's port is blocked and the PMA vents through a throttle sized so that the torsion
spring and the wearer lower the arm, not drop it), and its set-point voltage is ramped from the
controller's value at the trip to 0 V at ``stop_ramp_v_per_s`` (whatever the controller asks from
then on). The safe state is the exhaust open and the chamber empty or venting as the throttle's
law says it does: the PMA adds no energy, whatever its regulator does (a stuck one included).
With no trip the supervisor only observes: the voltages pass unchanged.

A fault is seen only through these checks: a slack cable or a dead load cell while the PMA law's
force is within the tolerance (near 0 bar, at the start of a ramp) is found once the force it
should read exceeds the tolerance, or by the stuck check.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cache
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from upes_twin.joints import JOINTS
from upes_twin.params.safety import SafetyParams
from upes_twin.plant.exhaust import SafetyExhaust, vent_joint
from upes_twin.plant.jit import kernel
from upes_twin.plant.pma import pull_force
from upes_twin.plant.regulator import Regulator, advance_chamber
from upes_twin.plant.sensors import LoadCellParams, LoadCellScale
from upes_twin.units import PA_PER_BAR

if TYPE_CHECKING:
    from upes_twin.plant.twin import Twin

FArray = NDArray[np.float64]
IArray = NDArray[np.int64]

#: Trip reasons by code (code 0: no trip), in the order the checks are made within a sample.
REASONS = (
    "",
    "watchdog_missed_sample",
    "load_cell_spike",
    "load_cell_stuck",
    "force_implausible",
    "pressure_implausible",
    "encoder_implausible",
    "force_limit",
    "pressure_limit",
    "supply_pressure_low",
    "angle_limit",
    "speed_limit",
    "voltage_rate_limit",
)
(
    _WATCHDOG,
    _SPIKE,
    _STUCK,
    _FORCE_IMPLAUSIBLE,
    _PRESSURE_IMPLAUSIBLE,
    _ENCODER,
    _FORCE,
    _PRESSURE,
    _SUPPLY,
    _ANGLE,
    _SPEED,
    _VOLTAGE_RATE,
) = range(1, len(REASONS))
#: The supervisor's state of a joint per sample, by code (RunResult.safety_state): observing,
#: in protective stop (tripped, not yet safe), in the safe state.
STATES = ("ok", "tripped", "safe")
#: Rows of the limits array (per joint): the checks' limits in SI units.
(
    _L_FORCE,
    _L_PRESSURE,
    _L_ANGLE_MIN,
    _L_ANGLE_MAX,
    _L_SPEED,
    _L_VOLTAGE_RATE,
    _L_TOL,
    _L_TOL_REL,
    _L_SPIKE,
    _L_ENCODER_RATE,
    _L_SUPPLY,
    _L_PRESSURE_TOL,
    _L_EMPTY,
    _L_READ_LO,
    _L_READ_HI,
) = range(15)
#: Rows of the integer state (per joint): trip reason, trip sample, safe sample (-1 before),
#: run lengths of the stuck check (repeats off the chain's rails, and all repeats), the force and
#: pressure checks, missed samples in a row (the link's).
(
    _S_REASON,
    _S_TRIP,
    _S_SAFE,
    _S_STUCK,
    _S_HELD,
    _S_FORCE_RUN,
    _S_PRESSURE_RUN,
    _S_MISSED,
) = range(8)
#: Rows of the float state (per joint): the regulator model's predicted pressure [Pa] and its
#: state (lumped: rate [Pa/s]; physical: valve opening [-] and chamber volume [m^3] in _F_AUX),
#: the set-point at the trip [V], the lowest and highest PMA-law force since the load cell's code
#: last changed [N].
_F_P, _F_RATE, _F_V_TRIP, _F_AUX, _F_HELD_LO, _F_HELD_HI = range(6)
#: A stuck check whose noise evidence never suffices: a run no sample count reaches [-].
_NEVER = 2**62


@kernel
def supervise(
    k: int,
    obs: FArray,
    voltage: FArray,
    watched: IArray,
    limits: FArray,
    counts: IArray,
    quadratic: FArray,
    max_contraction: float,
    inv_dt: float,
    ramp_v_per_sample: float,
    supply_pa: FArray,
    upper_pa: FArray,
    coef: FArray,
    substeps: int,
    vent: IArray,
    vent_k_dt: FArray,
    vent_b: float,
    vent_atm_pa: float,
    state: IArray,
    fstate: FArray,
    history: NDArray[np.int8],
) -> int:
    """Check sample k of the loop's arrays; override the set-points of tripped joints.

    ``obs`` (n, 6, 4) the loop's observation (rows of :data:`upes_twin.plant.twin.OBSERVATION`),
    ``voltage`` (n, 4) [V] the controllers' set-points, changed in place for tripped joints;
    ``watched`` (4,) 1 for a supervised joint; ``limits`` (15, 4) the ``_L_*`` rows [SI];
    ``counts`` (5,): the force-implausible, stuck (noise evidence), watchdog,
    pressure-implausible and stuck (held while the PMA law's force moves) sample counts; the PMA
    law
    ``quadratic`` (4, 4) [m^2, N] with ``max_contraction`` [-]; the regulators' supply and highest
    output pressures [Pa], coefficient rows ``coef`` and ``substeps`` (the twin's regulator
    model, :func:`upes_twin.plant.regulator.advance_chamber`, which predicts the chamber
    pressure; the physical model at the measured contraction); the safety exhaust's valve states
    ``vent`` (4,) (set to 1 on a trip) and throttle ``vent_k_dt`` (4,), ``vent_b``, ``vent_atm_pa``
    (:func:`upes_twin.plant.exhaust.vent_joint`, which predicts the vent);
    ``state`` (8, 4) int (``_S_*`` rows) and ``fstate`` (6, 4) float (``_F_*`` rows), changed in
    place; ``history[k]`` (n, 4) gets each joint's :data:`STATES` code. Returns the number of
    joints in protective stop.
    """
    stopped = 0
    for j in range(watched.shape[0]):
        if watched[j] == 0:
            continue
        p = obs[k, 2, j] * PA_PER_BAR
        q = quadratic[j]
        model = pull_force(q[0], q[1], q[2], q[3], max_contraction, p, obs[k, 3, j])
        if k == 0:
            fstate[_F_P, j], fstate[_F_RATE, j], fstate[_F_AUX, j] = p, 0.0, 0.0
            fstate[_F_HELD_LO, j], fstate[_F_HELD_HI, j] = model, model
        if state[_S_REASON, j] == 0:
            f = obs[k, 0, j]
            theta = obs[k, 5, j]
            reason = 0
            if state[_S_MISSED, j] >= counts[2]:
                reason = _WATCHDOG
            speed = 0.0
            rate = 0.0
            if k > 0:
                df = f - obs[k - 1, 0, j]
                if reason == 0 and k > 1 and abs(df) > limits[_L_SPIKE, j]:
                    # A spike: a jump beyond the limit into sample k-1 and back out of it.
                    before = obs[k - 1, 0, j] - obs[k - 2, 0, j]
                    if abs(before) > limits[_L_SPIKE, j] and before * df < 0.0:
                        reason = _SPIKE
                if df == 0.0:
                    railed = f <= limits[_L_READ_LO, j] or f >= limits[_L_READ_HI, j]
                    state[_S_STUCK, j] = 0 if railed else state[_S_STUCK, j] + 1
                    state[_S_HELD, j] += 1
                    fstate[_F_HELD_LO, j] = min(fstate[_F_HELD_LO, j], model)
                    fstate[_F_HELD_HI, j] = max(fstate[_F_HELD_HI, j], model)
                else:
                    state[_S_STUCK, j], state[_S_HELD, j] = 0, 0
                    fstate[_F_HELD_LO, j], fstate[_F_HELD_HI, j] = model, model
                moved = fstate[_F_HELD_HI, j] - fstate[_F_HELD_LO, j] > limits[_L_TOL, j]
                if reason == 0 and (
                    state[_S_STUCK, j] >= counts[1] or (state[_S_HELD, j] >= counts[4] and moved)
                ):
                    reason = _STUCK
                speed = abs(theta - obs[k - 1, 5, j]) * inv_dt
                rate = abs(voltage[k, j] - voltage[k - 1, j]) * inv_dt
            off = abs(f - model) > limits[_L_TOL, j] + limits[_L_TOL_REL, j] * model
            state[_S_FORCE_RUN, j] = state[_S_FORCE_RUN, j] + 1 if off else 0
            if reason == 0 and state[_S_FORCE_RUN, j] >= counts[0]:
                reason = _FORCE_IMPLAUSIBLE
            off = abs(p - fstate[_F_P, j]) > limits[_L_PRESSURE_TOL, j]
            state[_S_PRESSURE_RUN, j] = state[_S_PRESSURE_RUN, j] + 1 if off else 0
            if reason == 0 and state[_S_PRESSURE_RUN, j] >= counts[3]:
                reason = _PRESSURE_IMPLAUSIBLE
            if reason == 0 and speed > limits[_L_ENCODER_RATE, j]:
                reason = _ENCODER
            if reason == 0 and f > limits[_L_FORCE, j]:
                reason = _FORCE
            if reason == 0 and p > limits[_L_PRESSURE, j]:
                reason = _PRESSURE
            if reason == 0 and supply_pa[j] < limits[_L_SUPPLY, j]:
                reason = _SUPPLY
            if reason == 0 and not limits[_L_ANGLE_MIN, j] <= theta <= limits[_L_ANGLE_MAX, j]:
                reason = _ANGLE
            if reason == 0 and speed > limits[_L_SPEED, j]:
                reason = _SPEED
            if reason == 0 and rate > limits[_L_VOLTAGE_RATE, j]:
                reason = _VOLTAGE_RATE
            if reason != 0:
                state[_S_REASON, j] = reason
                state[_S_TRIP, j] = k
                fstate[_F_V_TRIP, j] = voltage[k - 1, j] if k > 0 else 0.0
                vent[j] = 1
        if state[_S_REASON, j] != 0:
            stopped += 1
            v = fstate[_F_V_TRIP, j] - ramp_v_per_sample * (k - state[_S_TRIP, j])
            voltage[k, j] = v if v > 0.0 else 0.0
            # Safe: the exhaust valve de-energised (the regulator's port blocked, whatever its
            # set-point) and the chamber empty or venting as the throttle's law says it does.
            if state[_S_SAFE, j] < 0 and k > state[_S_TRIP, j]:
                empty = p <= limits[_L_EMPTY, j]
                if empty or abs(p - fstate[_F_P, j]) <= limits[_L_PRESSURE_TOL, j]:
                    state[_S_SAFE, j] = k
            # The vent's pressure at the next sample, from this one's (the stop's prediction).
            fstate[_F_P, j] = vent_joint(p, vent_k_dt[j], vent_b, vent_atm_pa)
            fstate[_F_RATE, j], fstate[_F_AUX, j] = 0.0, 0.0
            history[k, j] = 2 if state[_S_SAFE, j] >= 0 else 1
        else:
            # The regulator model's pressure at the next sample, for this sample's set-point.
            fstate[_F_P, j], fstate[_F_RATE, j], fstate[_F_AUX, j] = advance_chamber(
                fstate[_F_P, j],
                fstate[_F_RATE, j],
                fstate[_F_AUX, j],
                supply_pa[j],
                upper_pa[j],
                voltage[k, j],
                obs[k, 3, j],
                coef[j],
                substeps,
            )
    return stopped


def _repeat_probability(noise_rms_lsb: float, n: int) -> float:
    """Worst case over the force's place within a code of the probability that n readings of a
    constant force with Gaussian noise of ``noise_rms_lsb`` [LSB] (rounded to codes) are one code
    [-]."""
    if noise_rms_lsb <= 0.0:
        return 1.0
    reach = math.ceil(8.0 * noise_rms_lsb) + 1
    edges = np.arange(-reach, reach + 1) + 0.5
    worst = 0.0
    for mu in np.linspace(0.0, 0.5, 11):
        cdf = 0.5 * (1.0 + np.vectorize(math.erf)((edges - mu) / (noise_rms_lsb * math.sqrt(2))))
        worst = max(worst, float(np.sum(np.diff(cdf) ** n)))
    return worst


@cache  # the same chain in every run of a batch: 1.5 ms of each run's set-up
def stuck_run_samples(noise_rms_lsb: float, fewest: int, false_alarm: float) -> int:
    """Samples in a row of one code off the rails before the stuck check trips [-]: the fewest
    n >= ``fewest`` for which a live reading with the chain's noise ``noise_rms_lsb`` [LSB]
    repeats n times with probability <= ``false_alarm``; a run no count reaches when not even
    10000 samples do (a quiet or noise-free chain: its repeats are no evidence)."""
    top = 10000
    if _repeat_probability(noise_rms_lsb, top) > false_alarm:
        return _NEVER
    lo, hi = fewest, max(fewest, 1)
    while _repeat_probability(noise_rms_lsb, hi) > false_alarm:
        lo, hi = hi, min(2 * hi, top)
    while lo < hi:
        mid = (lo + hi) // 2
        if _repeat_probability(noise_rms_lsb, mid) > false_alarm:
            lo = mid + 1
        else:
            hi = mid
    return max(hi, fewest)


class Supervisor:
    """One run's supervisor over the loop's arrays ``observation`` (n, 6, 4) and ``voltage``
    (n, 4) [V], watching the ``driven`` joints, whose load cells are the chain ``load_cell``
    describes. :meth:`check` is the loop's per-sample call."""

    def __init__(
        self,
        params: SafetyParams,
        quadratic: FArray,
        max_contraction: float,
        dt: float,
        driven: Sequence[str],
        load_cell: LoadCellParams | None = None,
    ) -> None:
        self.params = params
        self.dt = dt
        scale = LoadCellScale.of(load_cell if load_cell is not None else LoadCellParams())
        read_lo, read_hi = scale.range_n
        n = len(JOINTS)
        self.watched = np.array([int(params.enabled and j in driven) for j in JOINTS], np.int64)
        deg = math.pi / 180.0
        top = [
            (params.shoulder_max_deg if j.endswith("shoulder") else params.elbow_max_deg) * deg
            for j in JOINTS
        ]
        rows = (
            params.force_max_n,
            params.pressure_max_bar * PA_PER_BAR,
            params.angle_min_deg * deg,
            top,
            params.speed_max_rad_s,
            params.voltage_rate_max_v_s,
            params.implausible_tol_n,
            params.implausible_tol_rel,
            params.spike_n,
            params.encoder_rate_max_rad_s,
            params.supply_min_bar * PA_PER_BAR,
            params.pressure_tol_bar * PA_PER_BAR,
            params.empty_pressure_bar * PA_PER_BAR,
            read_lo + 0.5 * scale.lsb_n,
            read_hi - 0.5 * scale.lsb_n,
        )
        self.limits = np.array([np.broadcast_to(r, (n,)) for r in rows], dtype=float)
        #: Samples in a row of one load-cell code off the rails before a stuck trip [-].
        self.stuck_run = stuck_run_samples(
            scale.noise_rms_lsb, params.stuck_samples, params.stuck_false_alarm
        )
        self.counts = np.array(
            [
                params.implausible_samples,
                self.stuck_run,
                params.watchdog_missed_samples,
                params.pressure_implausible_samples,
                params.stuck_samples,
            ],
            np.int64,
        )
        self.state = np.zeros((8, n), np.int64)
        self.state[_S_SAFE] = -1
        self.fstate = np.zeros((6, n))
        #: Missed samples in a row per joint, (4,): set by the communication link (a fault).
        self.missed = self.state[_S_MISSED]
        self._quadratic = np.ascontiguousarray(quadratic, dtype=float)
        self._emax = float(max_contraction)
        self._ramp = params.stop_ramp_v_per_s * dt

    @classmethod
    def of(cls, twin: Twin, driven: Sequence[str]) -> Supervisor | None:
        """The supervisor of a run of ``twin`` on the ``driven`` joints, configured by the twin's
        ``[safety]`` parameters; None when they switch it off."""
        params = twin.params
        if not params.safety.enabled:
            return None
        return cls(
            params.safety,
            twin.pma.quadratic,
            params.pma.max_contraction,
            twin.dt,
            driven,
            params.load_cell,
        )

    def bind(
        self,
        observation: FArray,
        voltage: FArray,
        regulator: Regulator,
        exhaust: SafetyExhaust,
        history: NDArray[np.int8],
    ) -> tuple:
        """The arguments of :func:`supervise` after k, for the loop's arrays, the twin's
        regulators (their live supply and highest output pressures, their model), its safety
        exhaust valves (opened on a trip) and the per-sample state codes ``history`` (n, 4)."""
        return (
            observation,
            voltage,
            self.watched,
            self.limits,
            self.counts,
            self._quadratic,
            self._emax,
            1.0 / self.dt,
            self._ramp,
            regulator.supply_pa,
            regulator.upper_pa,
            regulator.coef,
            regulator.n_substeps,
            exhaust.open,
            exhaust.k_dt,
            exhaust.critical_ratio,
            exhaust.atmosphere_pa,
            self.state,
            self.fstate,
            history,
        )

    def trips(self) -> list[dict[str, object]]:
        """The latched trips: time [s], joint, reason, in JOINTS order."""
        return [
            {
                "time_s": float(self.state[_S_TRIP, j] * self.dt),
                "joint": JOINTS[j],
                "reason": REASONS[self.state[_S_REASON, j]],
            }
            for j in range(len(JOINTS))
            if self.state[_S_REASON, j]
        ]

    def time_to_safe_s(self) -> dict[str, float | None]:
        """Per tripped joint, seconds from the trip to the safe state (None: not reached)."""
        out: dict[str, float | None] = {}
        for j in np.flatnonzero(self.state[_S_REASON]):
            safe, trip = self.state[_S_SAFE, j], self.state[_S_TRIP, j]
            out[JOINTS[j]] = None if safe < 0 else float((safe - trip) * self.dt)
        return out
