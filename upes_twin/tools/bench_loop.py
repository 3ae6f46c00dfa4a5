"""The closed loop against MuJoCo's own cost in the run's own states, and its budget by piece.

For a scenario, one run is recorded first: per sample, what the drive train handed MuJoCo (every
control and activation, the PMA actuators' gain and bias rows), and the final ``qpos``. Then, in
interleaved rounds on one twin:

- ``loop_s``: :meth:`~upes_twin.sim.loop.ClosedLoop.run` of the assembled run (the compiled span
  where it applies, as a user's run takes it);
- ``python_s``: the same run with every sample in Python (``ClosedLoop.compiled = False``);
- ``bare_s``: MuJoCo alone stepping the same states: from the run's initial state, per sample the
  recorded inputs written into the model and data and ``substeps`` calls of C ``mj_step``, all
  in one compiled call (no Python per sample). Its final ``qpos`` must equal the loop's bit for
  bit (``same_state``), or the comparison is not like for like.

The budget per sample [us] times each piece alone in a compiled loop over the run's samples:
the controllers' compiled updates on the recorded forces, the supervisor on the recorded
observations, the two drive-train kernels, and the physics (``bare_s``); the rest of
``loop_s`` is the span's own work and the Python between spans (scheduled calls, the span's
set-up).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from upes_twin.control.controller import compiled_form
from upes_twin.control.safety import supervise
from upes_twin.joints import JOINTS
from upes_twin.plant import jit
from upes_twin.plant import twin as twin_module
from upes_twin.plant.drivetrain import after_physics, before_physics
from upes_twin.plant.twin import Twin
from upes_twin.sim import span
from upes_twin.sim.assemble import assemble
from upes_twin.sim.loop import ClosedLoop

#: The scenarios the loop is held against bare stepping on: one joint free, one joint with the
#: 4 kg load on its limit part of the time, four joints.
SAME_STATE_SCENARIOS = ("noload_elbow_260", "load4kg_elbow_260", "bilateral_260")

_mj_step: Any = None


def _replay(
    ctrl: np.ndarray,
    act: np.ndarray,
    gain: np.ndarray,
    bias: np.ndarray,
    d_ctrl: np.ndarray,
    d_act: np.ndarray,
    gainprm: np.ndarray,
    biasprm: np.ndarray,
    ids: np.ndarray,
    substeps: int,
    model: int,
    data: int,
) -> None:
    """Per sample k: the recorded inputs into MuJoCo, then ``substeps`` C ``mj_step`` calls."""
    for k in range(ctrl.shape[0]):
        d_ctrl[:] = ctrl[k]
        d_act[:] = act[k]
        for i in range(ids.shape[0]):
            a = ids[i]
            gainprm[a, 0] = gain[k, i, 0]
            gainprm[a, 1] = gain[k, i, 1]
            biasprm[a, 0] = bias[k, i, 0]
            biasprm[a, 1] = bias[k, i, 1]
            biasprm[a, 2] = bias[k, i, 2]
        for _ in range(substeps):
            _mj_step(model, data)


def _drivetrain(samples: int, before: tuple, after: tuple) -> None:
    """The two drive-train kernels ``samples`` times, without physics between them."""
    for _ in range(samples):
        before_physics(*before)
        after_physics(*after)


def _supervisor(samples: int, check: tuple) -> None:
    for k in range(samples):
        supervise(k, *check)


def _controllers(
    update: Any, state: np.ndarray, gains: np.ndarray, ref: np.ndarray, y: np.ndarray, dt: float
) -> float:
    """One joint's compiled update over the run's samples (reference ``ref`` (n, 3))."""
    sig = np.zeros(8)
    total = 0.0
    for k in range(y.shape[0]):
        total += update(state, gains, k * dt, y[k], ref[k, 0], ref[k, 1], ref[k, 2], sig)
    return total


_kernels: dict[str, Any] = {}


def _kernel(name: str) -> Any:
    """The bench's compiled loops (numba, cached), built at first use."""
    global _mj_step
    if not _kernels:
        from numba import njit, types

        _mj_step = span.mj_step_function()
        jit.dispatcher(before_physics)
        opts = {"cache": True, "error_model": "numpy"}
        a1, a2 = types.float64[::1], types.float64[:, ::1]
        update = types.FunctionType(span.update_type())
        _kernels["replay"] = njit(**opts)(_replay)
        _kernels["drivetrain"] = njit(**opts)(_drivetrain)
        _kernels["supervisor"] = njit(**opts)(_supervisor)
        _kernels["controllers"] = njit(
            types.float64(update, a1, a1, a2, a1, types.float64), **opts
        )(_controllers)
    return _kernels[name]


class _Recorder:
    """Wraps the drive train's first kernel: after it, keep what it handed MuJoCo."""

    def __init__(self, twin: Twin, samples: int) -> None:
        m, d = twin.model, twin.data
        self.twin, self.ids = twin, np.asarray(twin.index.pma_actuator_id, np.int64)
        self.ctrl = np.zeros((samples, m.nu))
        self.act = np.zeros((samples, m.na))
        self.gain = np.zeros((samples, len(JOINTS), 2))
        self.bias = np.zeros((samples, len(JOINTS), 3))
        self.k = 0
        self._m, self._d = m, d

    def __call__(self, *args: Any) -> int:
        out = before_physics(*args)
        k, m, d, ids = self.k, self._m, self._d, self.ids
        self.ctrl[k], self.act[k] = d.ctrl, d.act
        self.gain[k] = m.actuator_gainprm[ids, :2]
        self.bias[k] = m.actuator_biasprm[ids, :3]
        self.k += 1
        return out


def _fresh(
    name: str, twin: Twin, compiled: bool = True, duration_s: float | None = None
) -> ClosedLoop:
    loop = assemble(name, twin=twin, duration_s=duration_s)
    loop.compiled = compiled
    return loop


def same_state(name: str, repeats: int = 5, duration_s: float | None = None) -> dict[str, Any]:
    """The loop, the per-sample path and bare stepping of the same states (module docstring):
    per-round wall times [s] and the ratios taken within each round (min, median, max);
    ``duration_s`` [s] overrides the scenario's."""
    loop = assemble(name, duration_s=duration_s)
    twin = loop.twin
    samples = loop.n - 1
    recorder = _Recorder(twin, samples)
    loop.compiled = False
    twin_module.before_physics = recorder
    try:
        initial = _state(twin)
        loop.run()
    finally:
        twin_module.before_physics = before_physics
    recorded_qpos = twin.data.qpos.copy()
    m, d = twin.model, twin.data
    replay = _kernel("replay")

    def bare() -> None:
        _set_state(twin, initial)
        replay(
            recorder.ctrl,
            recorder.act,
            recorder.gain,
            recorder.bias,
            d.ctrl,
            d.act,
            m.actuator_gainprm,
            m.actuator_biasprm,
            recorder.ids,
            twin.substeps,
            m._address,
            d._address,
        )

    rounds: dict[str, list[float]] = {"loop_s": [], "python_s": [], "bare_s": []}
    finals = {}
    for _ in range(repeats + 1):  # the first round not counted (caches)
        for key, compiled in (("loop_s", True), ("python_s", False), ("bare_s", None)):
            if compiled is None:
                start = time.perf_counter()
                bare()
            else:
                run = _fresh(name, twin, compiled, duration_s)
                start = time.perf_counter()
                run.run()
            rounds[key].append(time.perf_counter() - start)
            finals[key] = twin.data.qpos.copy()
    for values in rounds.values():
        del values[0]
    same = all(np.array_equal(q, recorded_qpos) for q in finals.values())
    out: dict[str, Any] = {"scenario": name, "samples": samples, "same_state": same, **rounds}
    for key in ("loop_s", "python_s"):
        ratios = [a / b for a, b in zip(rounds[key], rounds["bare_s"], strict=True)]
        out[key.replace("_s", "_over_bare")] = _spread(ratios)
    out["budget_us"] = budget(
        _fresh(name, twin, True, duration_s), min(rounds["bare_s"]), min(rounds["loop_s"])
    )
    return out


def budget(loop: ClosedLoop, bare_s: float, loop_s: float) -> dict[str, float]:
    """Per-sample cost of each piece [us] (module docstring) of a freshly assembled ``loop``
    (run here), best of three; ``bare_s`` and ``loop_s`` the measured runs [s]."""
    twin = loop.twin
    samples = loop.n - 1
    loop.run()  # the run's observations, for the controllers' and the supervisor's inputs
    obs = loop.observation.copy()
    pieces: dict[str, float] = {}

    def best(fn: Any) -> float:
        times = []
        for _ in range(3):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        return 1e6 * min(times) / samples

    controllers = _kernel("controllers")
    total = 0.0
    for d in loop.drives:
        j = JOINTS.index(d.joint)
        y = np.ascontiguousarray(obs[:samples, 0, j])
        ref = np.ascontiguousarray(loop.desired[:samples, j, :])

        def one(d: Any = d, y: np.ndarray = y, ref: np.ndarray = ref) -> None:
            form = compiled_form(d.controller)
            assert form is not None
            controllers(jit.dispatcher(form.update), form.state, form.gains, ref, y, twin.dt)

        total += best(one)
    pieces["controllers"] = total
    if loop.supervisor is not None:
        check = loop.supervisor.bind(
            obs, loop.voltage.copy(), twin.regulator, twin.exhaust, loop.safety_state.copy()
        )
        pieces["supervisor"] = best(lambda: _kernel("supervisor")(samples, check))
    twin.reset()
    pieces["drive_train"] = best(
        lambda: _kernel("drivetrain")(samples, twin._before_args, twin._after_args)
    )
    pieces["physics"] = 1e6 * bare_s / samples
    pieces["loop"] = 1e6 * loop_s / samples
    pieces["rest"] = pieces["loop"] - sum(
        pieces[k] for k in ("controllers", "supervisor", "drive_train", "physics") if k in pieces
    )
    return pieces


def _state(twin: Twin) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import mujoco

    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    full = np.zeros(mujoco.mj_stateSize(twin.model, spec))
    mujoco.mj_getState(twin.model, twin.data, full, spec)
    return full, twin.model.actuator_gainprm.copy(), twin.model.actuator_biasprm.copy()


def _set_state(twin: Twin, state: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    import mujoco

    full, gain, bias = state
    mujoco.mj_setState(twin.model, twin.data, full, mujoco.mjtState.mjSTATE_INTEGRATION)
    twin.model.actuator_gainprm[:] = gain
    twin.model.actuator_biasprm[:] = bias


def _spread(values: list[float]) -> dict[str, float]:
    ordered = sorted(values)
    return {"min": ordered[0], "median": ordered[len(ordered) // 2], "max": ordered[-1]}


def span_cost(name: str = "noload_elbow_260", cuts: int = 200, repeats: int = 5) -> dict[str, Any]:
    """What a compiled span costs beyond its samples: the run of ``name`` as a user's run takes
    it (one span per trajectory piece) against the same run cut into ``cuts`` more spans by
    scheduled calls that do nothing (as a live stream's chunks or progress lines cut it); best
    wall time [s] of ``repeats`` interleaved rounds each, and the difference per cut [s]."""

    def timed(n_cuts: int) -> float:
        loop = assemble(name)
        for k in np.linspace(1, loop.n - 1, n_cuts, dtype=int):
            loop.schedule(int(k), _nothing)
        t0 = time.perf_counter()
        loop.run()
        return time.perf_counter() - t0

    timed(cuts)  # numba's cache and the first run's own costs, not counted
    rounds: dict[int, list[float]] = {0: [], cuts: []}
    for _ in range(repeats):
        for n_cuts, times in rounds.items():
            times.append(timed(n_cuts))
    uncut, cut = min(rounds[0]), min(rounds[cuts])
    return {
        "scenario": name,
        "cuts": cuts,
        "repeats": repeats,
        "uncut_s": uncut,
        "cut_s": cut,
        "per_span_s": (cut - uncut) / cuts,
    }


def _nothing() -> None:
    """A scheduled call that only ends a span."""


def batch_against_rollout(
    runs: int = 32, duration_s: float = 20.0, processes: int = 2, repeats: int = 3
) -> dict[str, Any]:
    """``runs`` closed-loop runs of ``duration_s`` of the bilateral scenario on a worker pool of
    ``processes`` (start-up included), against MuJoCo's ``rollout.Rollout(nthread=processes)``
    stepping the same model open loop from the run's initial state for the same simulated time
    (the ceiling of any batch of this model on these cores); interleaved rounds, wall [s] and
    the ratio within each round (min, median, max)."""
    import mujoco
    from mujoco import rollout

    from upes_twin.batch.engine import Job, run_many
    from upes_twin.sim.scenario import load_scenario

    scn, path = load_scenario("bilateral_260")
    scn = scn.model_copy(update={"duration_s": duration_s})
    jobs = [Job(scn.model_dump(), str(path), seed=s) for s in range(runs)]
    twin = assemble(scn, path).twin
    m = twin.model
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    start = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, twin.data, start, spec)
    chunk = 1000  # steps per rollout call: bounds the state output to runs x chunk x nstate
    steps = round(duration_s / m.opt.timestep)
    control = np.tile(twin.data.ctrl, (1, chunk, 1))
    datas = [mujoco.MjData(m) for _ in range(processes)]
    out = np.zeros((runs, chunk, start.size))

    def ceiling() -> None:
        state = np.tile(start, (runs, 1))
        with rollout.Rollout(nthread=processes) as pool:
            for _ in range(steps // chunk):
                pool.rollout(m, datas, state, control, state=out)
                state = out[:, -1, :].copy()

    rounds: dict[str, list[float]] = {"batch_s": [], "rollout_s": []}
    for _ in range(repeats):
        for key, fn in (
            ("batch_s", lambda: run_many(jobs, processes, progress=False, in_process=False)),
            ("rollout_s", ceiling),
        ):
            t0 = time.perf_counter()
            fn()
            rounds[key].append(time.perf_counter() - t0)
    ratios = [b / r for b, r in zip(rounds["batch_s"], rounds["rollout_s"], strict=True)]
    return {
        "runs": runs,
        "simulated_s": duration_s,
        "processes": processes,
        **rounds,
        "batch_over_rollout": _spread(ratios),
    }
