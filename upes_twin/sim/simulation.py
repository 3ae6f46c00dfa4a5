"""The closed loop: a scenario's controllers drive the twin; the run's signals and metrics."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from upes_twin.control import controller as registry
from upes_twin.control.modes import ModeManager, ModeParams
from upes_twin.errors import ConfigError, format_validation_error
from upes_twin.joints import JOINTS, joint_kind
from upes_twin.params import TwinParams
from upes_twin.plant.twin import OBSERVATION, Twin
from upes_twin.sim import metrics
from upes_twin.sim.scenario import Scenario, scenario_params
from upes_twin.sim.trajectories import evaluate, jump_times

PROGRESS_EVERY_S = 1.0  # simulated seconds between progress callbacks


@dataclass
class RunResult:
    """Signals of one run at the controller rate and its metrics.

    Arrays are (samples, 4) in JOINTS order; ``signals[joint]`` is (samples, k) for a driven joint
    with names ``signal_names[joint]``.
    """

    scenario: Scenario
    params: TwinParams
    t: np.ndarray
    desired: np.ndarray  # (n, 4, 3): force [N], rate [N/s], acceleration [N/s^2]
    voltage: np.ndarray  # [V]
    observation: np.ndarray  # (n, len(OBSERVATION), 4)
    driven: list[str]
    controllers: dict[str, str]
    gains: dict[str, dict[str, float]]
    signals: dict[str, np.ndarray] = field(default_factory=dict)
    signal_names: dict[str, tuple[str, ...]] = field(default_factory=dict)
    metrics: dict[str, dict[str, float]] = field(default_factory=dict)
    #: The compiled model the run stepped and its index, (MjModel, ModelIndex): the recording's
    #: 3D view reuses it instead of compiling the model again.
    plant: tuple[Any, Any] | None = None

    def series(self, name: str) -> np.ndarray:
        """An observation row over time, (samples, 4): one of OBSERVATION."""
        return self.observation[:, OBSERVATION.index(name), :]


def _schedule(scn: Scenario, n: int, dt: float) -> list[tuple[int, int, float]]:
    """Disturbance events as (sample, dof joint index, torque change [N m])."""
    events = []
    for dist in scn.disturbance:
        j = JOINTS.index(dist.joint)
        events.append((round(dist.t0 / dt), j, dist.torque_Nm))
        events.append((round((dist.t0 + dist.duration_s) / dt), j, -dist.torque_Nm))
    return sorted(e for e in events if e[0] < n)


def assist_mode_reference(
    scn: Scenario, t: np.ndarray, seed: int, base: ModeParams | None = None
) -> np.ndarray:
    """Desired force, rate, acceleration (n, 4, 3) from the scenario's intent source and modes.

    The intent does not depend on the plant, so the whole reference is computed before the run,
    sample by sample as the device would; the source draws from its own stream of the run's seed.
    The scenario's ``assist_modes.modes`` apply over ``base`` (the tree's ``[modes]``).
    """
    from upes_twin.control import intent

    spec = scn.assist_modes
    try:
        manager = ModeManager(ModeParams(**{**(base or ModeParams()).model_dump(), **spec.modes}))
    except ValidationError as err:
        raise ConfigError(format_validation_error(err, f"{scn.name}: assist_modes.modes")) from None
    source = intent.create(
        spec.intent,
        spec.intent_params,
        np.random.default_rng([seed, 1]),
        f"{scn.name}: assist_modes",
    )
    return np.array([manager.update(tk, source.update(tk)).copy() for tk in t.tolist()])


def run(
    scn: Scenario,
    where: Path | None = None,
    *,
    params: TwinParams | None = None,
    seed: int | None = None,
    controller: str | None = None,
    progress: Callable[[float], None] | None = None,
    on_chunk: Callable[[RunResult, int, int], None] | None = None,
    chunk_s: float = 0.5,
) -> RunResult:
    """Simulate a scenario in closed loop; ``seed`` and ``controller`` override the scenario's.

    ``progress(t)`` is called about once per simulated second. ``on_chunk(result, k0, k1)`` is
    called each ``chunk_s`` of simulated time once samples k0..k1-1 are in ``result`` (live
    streaming), and once with k0 = k1 = 0 before the first step, when the result's model and
    arrays exist (for what can be sent before any sample); the metrics exist only in the returned
    result.
    """
    params = params or scenario_params(scn, where)
    seed = scn.seed if seed is None else seed
    twin = Twin(params, seed)
    dt = twin.dt
    n = int(round(scn.duration_s / dt)) + 1
    t = np.arange(n) * dt
    desired = np.zeros((n, len(JOINTS), 3))
    modes = assist_mode_reference(scn, t, seed, params.modes) if scn.assist_modes else None
    ctrls, names, gains = [], {}, {}
    for spec in scn.joint:
        j = JOINTS.index(spec.name)
        desired[:, j, :] = modes[:, j, :] if modes is not None else evaluate(spec.trajectory, t)
        name = controller or scn.controller_of(spec)
        where_txt = f"{where or scn.name}: joint {spec.name} gains"
        ctrl = registry.create(name, joint_kind(spec.name), dt, spec.gains, where_txt)
        ctrls.append((j, ctrl))
        names[spec.name] = name
        gains[spec.name] = registry.controller_params(
            name, joint_kind(spec.name), spec.gains
        ).model_dump()
    driven = [JOINTS[j] for j, _ in ctrls]
    events = _schedule(scn, n, dt)
    dof = twin.index.dof_adr
    applied = twin.data.qfrc_applied
    every = max(1, round(PROGRESS_EVERY_S / dt))
    times = t.tolist()
    voltage = np.zeros((n, len(JOINTS)))
    obs = np.zeros((n, len(OBSERVATION), len(JOINTS)))
    signals = {JOINTS[j]: np.zeros((n, len(c.SIGNALS))) for j, c in ctrls}
    result = RunResult(
        scn,
        params,
        t,
        desired,
        voltage,
        obs,
        driven,
        names,
        gains,
        signals,
        {JOINTS[j]: tuple(c.SIGNALS) for j, c in ctrls},
        plant=(twin.model, twin.index),
    )
    # Each sample goes straight into the result's arrays: no objects pile up over the run.
    chunk = max(1, round(chunk_s / dt)) if on_chunk is not None and chunk_s else n + 1
    u = [0.0] * len(JOINTS)
    # Per driven joint: its update and signals methods, where its signals go, its reference as
    # lists of floats (the controllers do float arithmetic, not numpy scalar arithmetic).
    loops = [
        (
            j,
            c.update,
            c.signals,
            signals[JOINTS[j]],
            desired[:, j, 0].tolist(),
            desired[:, j, 1].tolist(),
            desired[:, j, 2].tolist(),
        )
        for j, c in ctrls
    ]
    step, sample = twin.step, twin.sample
    next_event = events[0][0] if events else n
    if on_chunk is not None:
        on_chunk(result, 0, 0)
    for k in range(n):
        obs[k] = sample
        y = twin.measured
        tk = times[k]
        for j, update, signals_of, kept, xd, vd, ad in loops:
            u[j] = update(tk, y[j], xd[k], vd[k], ad[k])
            kept[k] = signals_of()
        voltage[k] = u
        if k == next_event:
            while events and events[0][0] == k:
                _, j, dtau = events.pop(0)
                applied[dof[j]] += dtau
            next_event = events[0][0] if events else n
        if k + 1 < n:
            step(u)
        if progress is not None and k % every == 0:
            progress(tk)
        if (k + 1) % chunk == 0:
            on_chunk(result, k + 1 - chunk, k + 1)
    if on_chunk is not None and n % chunk:
        on_chunk(result, n - n % chunk, n)
    result.metrics = compute_metrics(result)
    return result


def compute_metrics(res: RunResult) -> dict[str, dict[str, float]]:
    """Tracking metrics per driven joint, plus jump metrics after each discontinuity."""
    out = {}
    y = res.series("measured_force_N")
    specs = {s.name: s for s in res.scenario.joint}
    for name in res.driven:
        j = JOINTS.index(name)
        m = metrics.tracking(y[:, j], res.desired[:, j, 0])
        jumps = [tj for tj in jump_times(specs[name].trajectory) if tj < res.t[-1]]
        if jumps:  # only a jump inside the run has a response to measure
            m.update(
                metrics.jump_response(
                    res.t, y[:, j], res.desired[:, j, 0], res.voltage[:, j], jumps[0]
                )
            )
        out[name] = m
    return out
