"""The closed loop of a run: one body per 5 ms control sample, public as :meth:`ClosedLoop.step`
and run whole by :meth:`ClosedLoop.run`. Runs are wired by :mod:`upes_twin.sim.assemble`.

Per control sample k (time t_k = k dt):

1. the scheduled calls of sample k (``at``: disturbances, faults, progress, recorder chunks);
2. the twin's sample goes into ``observation[k]``;
3. each driven joint's controller turns the measured force [N] and the reference (force [N],
   rate [N/s], acceleration [N/s^2]) into a voltage [V], plus the external input of
   :meth:`ClosedLoop.step` if any (a residual); a joint without a controller takes the external
   input as its set-point (0 V without one). Signals go into ``signals[joint][k]`` when
   recorded, the set-points into ``voltage[k]``;
4. the safety supervisor (if any) checks sample k and replaces the set-points of the joints in
   protective stop (:mod:`upes_twin.control.safety`, one compiled call);
5. the per-sample hooks ``each_sample(k)`` (e.g. the wearer's torque), then ``before_step(k,
   u)`` (an injected regulator fault: what the valves do with the set-points);
6. the twin steps with the voltages held (not after the last sample), then the air supply books
   the new state and sets the regulators' supply pressure [bar] (``supply``), then the
   ``after_step`` hooks change the new sample (injected sensor and link faults).

The reference is known before the run (trajectories, and the assist modes driven by an intent
source that does not depend on the plant). The hook lists are built once; the scheduled calls
split a whole run into spans of samples that run without any test. A controller's exception
becomes :class:`~upes_twin.errors.ControllerFailure` naming the controller, joint and time.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from upes_twin.control.safety import supervise
from upes_twin.errors import ConfigError, ControllerFailure
from upes_twin.joints import JOINTS
from upes_twin.plant import jit
from upes_twin.plant.observation import CONTRACTION, OBSERVATION
from upes_twin.plant.twin import Twin
from upes_twin.sim.result import RunResult, compute_metrics, safety_report

if TYPE_CHECKING:
    from upes_twin.control.controller import Controller
    from upes_twin.control.intent import IntentSource
    from upes_twin.control.modes import ModeManager
    from upes_twin.control.safety import Supervisor
    from upes_twin.sim.scenario import Scenario
    from upes_twin.sim.span import Span

#: ``supply(chamber_pressure_pa, contraction)``: books the twin's latest state (chamber gauge
#: pressure [Pa] and PMA contraction [-], (4,) each, live arrays: read, do not keep) and returns
#: the regulators' supply pressure for the next step [bar, gauge], e.g.
#: :meth:`upes_twin.plant.supply.AirSupply.step`.
SupplyHook = Callable[[np.ndarray, np.ndarray], float]


@dataclass(frozen=True)
class Drive:
    """One driven joint: its controller plugin and the name it is registered under."""

    joint: str  #: one of JOINTS
    name: str  #: the controller's registry name (reported when it fails)
    controller: Controller


class Observation:
    """The latest sample of a loop, in the device's units; every field a live (4,) array in
    JOINTS order (overwritten by the next step: :meth:`copy` keeps one).

    ``k`` is the sample's index and ``t_s`` its time [s]; ``voltage_V`` the set-points [V] held
    over the step that led to it (after the supervisor); ``safety_state`` the supervisor's state
    codes (:data:`upes_twin.control.safety.STATES`) after its latest check.
    """

    __slots__ = (
        "k",
        "t_s",
        "measured_force_N",
        "measured_angle_rad",
        "pressure_bar",
        "cable_tension_N",
        "contraction",
        "joint_angle_rad",
        "safety_state",
        "voltage_V",
    )
    FIELDS = __slots__[2:]

    def __init__(self, sample: np.ndarray, safety_state: np.ndarray, voltage: np.ndarray) -> None:
        self.k, self.t_s = 0, 0.0
        for name in OBSERVATION:
            setattr(self, name, sample[OBSERVATION.index(name)])
        self.safety_state, self.voltage_V = safety_state, voltage

    def copy(self) -> Observation:
        """A snapshot that later steps do not change."""
        out = object.__new__(Observation)
        out.k, out.t_s = self.k, self.t_s
        for name in self.FIELDS:
            setattr(out, name, getattr(self, name).copy())
        return out

    def __repr__(self) -> str:
        return f"Observation(k={self.k}, t_s={self.t_s:.3f}, ...)"


def mode_reference(source: IntentSource, manager: ModeManager, t: np.ndarray) -> np.ndarray:
    """The reference the mode manager gives at times t [s] (n,), driven sample by sample by the
    intent source's requests, as the device would: force [N], rate [N/s], acceleration [N/s^2],
    (n, 4, 3). Neither depends on the plant, so it is computed before the run."""
    out = np.empty((t.size, len(JOINTS), 3))
    for k, tk in enumerate(t.tolist()):
        requested = source.update(tk)
        if requested is not None:
            manager.request(tk, requested)
        manager.reference(tk, out[k])
    return out


def _no_step(u: list[float]) -> None:
    """The last sample is not stepped: nothing comes after it."""


class ClosedLoop:
    """One run of ``twin`` (freshly reset) with ``drives`` tracking ``desired``.

    ``desired`` (samples, 4, 3): force [N], rate [N/s], acceleration [N/s^2] per joint, JOINTS
    order; its length sets the samples, t = k dt. The output arrays exist from construction
    (a recorder may hold them before the run): ``observation`` (samples, len(OBSERVATION), 4),
    ``voltage`` (samples, 4) [V], ``safety_state`` (samples, 4), ``signals[joint]`` (samples,
    len(SIGNALS)) if ``record_signals``.

    Hooks (module docstring for their order): ``at`` (k, fn) pairs, fn() called before sample k
    (k = samples: after the last one), in the given order within a sample; ``supervisor`` checks
    each sample and may replace its set-points; ``each_sample`` called with k after the
    controllers; ``before_step`` called with k and the set-points about to be held (a list it
    may change: what reaches the regulators); ``supply`` called now and after each step (see
    SupplyHook); ``after_step`` called after each step and the supply, before the new sample is
    read; ``on_close`` called once by :meth:`close` (what undoes a run's changes to the model).

    ``scenario``, ``gains`` (joint -> the gains as run), ``watched`` (the joints the run is about:
    the supervisor's, the metrics'; default the driven ones) and ``unsupervised_because`` describe
    the run in :attr:`run_result`.
    """

    #: Take the compiled span (:mod:`upes_twin.sim.span`) where it applies; False keeps every
    #: sample in Python (the reference the compiled path is tested against, bit for bit).
    compiled: bool = True

    def __init__(
        self,
        twin: Twin,
        drives: Sequence[Drive],
        desired: np.ndarray,
        *,
        record_signals: bool = True,
        supervisor: Supervisor | None = None,
        at: Iterable[tuple[int, Callable[[], object]]] = (),
        each_sample: Iterable[Callable[[int], object]] = (),
        before_step: Iterable[Callable[[int, list[float]], object]] = (),
        after_step: Iterable[Callable[[], object]] = (),
        supply: SupplyHook | None = None,
        on_close: Iterable[Callable[[], object]] = (),
        scenario: Scenario | None = None,
        gains: dict[str, dict[str, Any]] | None = None,
        watched: Sequence[str] | None = None,
        unsupervised_because: str = "",
    ) -> None:
        self.twin = twin
        self.drives = tuple(drives)
        self.desired = desired
        self.supervisor = supervisor
        self.n = n = desired.shape[0]
        self.t = np.arange(n) * twin.dt
        self.observation = np.zeros((n, len(OBSERVATION), len(JOINTS)))
        self.voltage = np.zeros((n, len(JOINTS)))
        #: The safety supervisor's state per sample and joint (codes of
        #: :data:`upes_twin.control.safety.STATES`; 0 without a supervisor).
        self.safety_state = np.zeros((n, len(JOINTS)), np.int8)
        self.signals = (
            {d.joint: np.zeros((n, len(d.controller.SIGNALS))) for d in self.drives}
            if record_signals
            else {}
        )
        #: The next sample to run (``n``: the run is over).
        self.k = 0
        #: Whether the supervisor replaced set-points in the latest sample (protective stop).
        self.stopped = False
        self._calls: dict[int, list[Callable[[], object]]] = {}
        for k, fn in at:
            if not 0 <= k <= n:
                raise ValueError(f"scheduled call at sample {k} outside 0-{n}")
            self._calls.setdefault(k, []).append(fn)
        self._on_close = tuple(on_close)
        self._closed = False
        # Per driven joint: its update and signals methods, where its signals go, its reference
        # as lists of floats (the controllers do float arithmetic, not numpy scalar arithmetic).
        # Signals not recorded: the builtin ``tuple`` (returns the empty tuple) into a scratch
        # list, ~40 ns a joint against ~500 ns for a plugin's signals() into an array row.
        scratch: list[tuple[float, ...]] = [()] * n
        bound = []
        for d in self.drives:
            j, kept = JOINTS.index(d.joint), self.signals.get(d.joint)
            ref = desired[:, j, :]
            bound.append(
                (
                    j,
                    d.controller.update,
                    tuple if kept is None else d.controller.signals,
                    scratch if kept is None else kept,
                    ref[:, 0].tolist(),
                    ref[:, 1].tolist(),
                    ref[:, 2].tolist(),
                )
            )
        self._names = {JOINTS.index(d.joint): d.name for d in self.drives}
        undriven = tuple(j for j in range(len(JOINTS)) if j not in self._names)
        after: tuple[Callable[[], object], ...] = ()
        if supply is not None:
            set_supply, chamber_pa = twin.set_supply_bar, twin.chamber_pressure_pa
            eps = twin.sample[CONTRACTION]
            set_supply(supply(chamber_pa, eps))
            after = (lambda: set_supply(supply(chamber_pa, eps)),)
        check = (
            supervisor.bind(
                self.observation, self.voltage, twin.regulator, twin.exhaust, self.safety_state
            )
            if supervisor
            else None
        )
        self._u = [0.0] * len(JOINTS)
        #: The set-points [V] held over the latest step, after the supervisor and the valve
        #: hooks (JOINTS order; a live list).
        self.held = self._u
        self._body = (
            tuple(bound),
            undriven,
            tuple(each_sample),
            tuple(before_step),
            after + tuple(after_step),
            check,
            self.t.tolist(),
        )
        self._fast: Span | None | bool = False  # not looked for yet
        self._state_now = np.zeros(len(JOINTS), np.int8)
        self._voltage_now = np.zeros(len(JOINTS))
        #: The latest sample (:meth:`step` returns it): live arrays, see :class:`Observation`.
        self.latest = Observation(twin.sample, self._state_now, self._voltage_now)
        driven = [d.joint for d in self.drives]
        self._unsupervised_because = unsupervised_because
        #: The run's result, filling as it runs (the metrics and safety report come with
        #: :meth:`result`).
        self.run_result = RunResult(
            scenario,
            twin.params,
            self.t,
            desired,
            self.voltage,
            self.observation,
            list(watched) if watched is not None else driven,
            {d.joint: d.name for d in self.drives},
            dict(gains or {}),
            self.signals,
            {d.joint: tuple(d.controller.SIGNALS) for d in self.drives},
            safety_state=self.safety_state,
            plant=(twin.model, twin.index),
            seed=twin.seed,
        )

    # -- the one sample body ----------------------------------------------------------------
    def _span(self, k0: int, k1: int, extra: list[float] | None) -> None:
        """Samples k0..k1-1 (no scheduled call inside); ``extra`` (4,) added to every sample's
        set-points (a driven joint's residual, an undriven joint's set-point), or None."""
        drives, undriven, hooks, before, after, check, times = self._body
        if extra is None and k1 < self.n and self._compiled_span() is not None:
            self._fast.run(k0, k1, self._u)  # the same samples in one compiled call
            self.stopped = bool(self.safety_state[k1 - 1].any())
            self.k = k1
            return
        twin, u, obs, voltage = self.twin, self._u, self.observation, self.voltage
        sample, force = twin.sample, twin.sample[0]
        step = twin.step
        if k1 == self.n:
            step, after = _no_step, ()
        for k in range(k0, k1):
            obs[k] = sample
            y = force.tolist()
            tk = times[k]
            try:  # free in CPython 3.11+ until something raises
                if extra is None:
                    for j, update, signals_of, kept, xd, vd, ad in drives:
                        u[j] = update(tk, y[j], xd[k], vd[k], ad[k])
                        kept[k] = signals_of()
                else:
                    for j, update, signals_of, kept, xd, vd, ad in drives:
                        u[j] = update(tk, y[j], xd[k], vd[k], ad[k]) + extra[j]
                        kept[k] = signals_of()
                    for j in undriven:
                        u[j] = extra[j]
            except Exception as err:
                raise ControllerFailure(self._names[j], JOINTS[j], tk, err) from err
            voltage[k] = u
            self.stopped = False
            if check is not None and supervise(k, *check):
                u[:] = voltage[k].tolist()
                self.stopped = True
            for hook in hooks:
                hook(k)
            for valve in before:
                valve(k, u)
            step(u)
            for hook in after:
                hook()
        self.k = k1

    def _compiled_span(self) -> Span | None:
        """The compiled path (:mod:`upes_twin.sim.span`) if every drive is compiled, no
        per-sample hook is given and the kernels are not interpreted (:func:`jit.interpret`),
        else None; found at the first span."""
        if self._fast is False:
            drives, undriven, hooks, before, after, check, times = self._body
            self._fast = None
            if self.compiled and not (hooks or before or after or jit.interpreting()):
                from upes_twin.sim.span import Span

                self._fast = Span.of(
                    self.twin,
                    self.drives,
                    self.desired,
                    self.observation,
                    self.voltage,
                    self.signals,
                    check,
                )
        return self._fast

    def schedule(self, k: int, fn: Callable[[], object]) -> None:
        """Call fn() before sample k (k = samples: after the last one), after the calls already
        scheduled there; for a sample not yet run."""
        if not self.k <= k <= self.n:
            raise ValueError(f"scheduled call at sample {k} outside {self.k}-{self.n}")
        self._calls.setdefault(k, []).append(fn)

    def _scheduled(self, k: int) -> None:
        for fn in self._calls.get(k, ()):
            fn()

    # -- public ---------------------------------------------------------------------------------
    def step(self, u: Sequence[float] | np.ndarray | None = None) -> Observation:
        """Run one sample with ``u`` (4,) [V] in JOINTS order added to the set-points (a driven
        joint's residual on its controller, an undriven joint's set-point; None: nothing added)
        and advance 5 ms; the new sample (:attr:`latest`, live arrays).

        The last sample of the run is not stepped (nothing comes after it): step() is allowed
        while ``k < n - 1``; :meth:`result` finishes the run."""
        k = self.k
        if k >= self.n - 1:
            raise RuntimeError(f"the run is at its last sample ({self.n - 1}): nothing to step")
        extra = None
        if u is not None:
            extra = u.tolist() if isinstance(u, np.ndarray) else list(u)
            if len(extra) != len(JOINTS):
                raise ConfigError(
                    f"step: expected {len(JOINTS)} voltages ({', '.join(JOINTS)}), got {len(extra)}"
                )
        self._scheduled(k)
        self._span(k, k + 1, extra)
        latest = self.latest
        latest.k, latest.t_s = k + 1, self.twin.time
        self._state_now[:] = self.safety_state[k]
        self._voltage_now[:] = self.voltage[k]
        return latest

    def run(self) -> None:
        """Run the remaining samples and the calls scheduled after the last one."""
        n, k = self.n, self.k
        if k >= n:
            return
        bounds = sorted({k, max(n - 1, k), n, *(c for c in self._calls if c > k)})
        for k0, k1 in zip(bounds, bounds[1:], strict=False):
            self._scheduled(k0)
            self._span(k0, k1, None)
        self._scheduled(n)
        self.k = n
        self.close()

    def result(self) -> RunResult:
        """The run's result: the remaining samples are run first; with its metrics and the
        supervisor's report."""
        self.run()
        res = self.run_result
        if not res.safety:
            res.metrics = compute_metrics(res)
            res.safety = safety_report(res, self.supervisor)
            if self._unsupervised_because:
                res.safety["off_because"] = self._unsupervised_because
        return res

    def close(self) -> None:
        """Undo what the run changed in the model (a broken cable mended); once."""
        if not self._closed:
            self._closed = True
            for fn in self._on_close:
                fn()
