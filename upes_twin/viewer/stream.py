"""Sending a run to Rerun: live while it runs, or recorded into an .rrd file.

Everything time-varying is sent column-wise on the ``sim_time`` timeline (simulated seconds),
one ``send_chunks`` per range of samples (:func:`upes_twin.viewer.columns.make_chunks`), never
one ``rr.log`` per sample. The static parts are logged once, one ``rec.log`` per entity (the
recording's batcher thread builds their chunks). The plots are those of
:mod:`upes_twin.viewer.plots`, the device is under ``/world`` (:mod:`upes_twin.viewer.scene3d`),
the info documents those of :mod:`upes_twin.viewer.info`.

A run loop can stream while it runs: :func:`log_static` once (the blueprint first), then
:func:`log_chunk` for each new range of samples (e.g. every 0.1 s of simulated time;
``log_chunk`` reads only rows ``k0:k1`` of the result's arrays, so a RunResult around
preallocated arrays works), then :func:`log_info` once the metrics are known.
:class:`RunRecorder` writes an .rrd file started with the run (:func:`run_recorded`,
``upes-twin run --save``): Rerun encodes and writes on its own threads, so what it sends is
written on the second core while Python goes on. :func:`save_run` records a finished run the
same way.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from upes_twin.errors import ConfigError
from upes_twin.files import move_into_place
from upes_twin.joints import JOINTS
from upes_twin.sim.scenario import Scenario
from upes_twin.sim.simulation import RunResult
from upes_twin.viewer.columns import (
    SCALARS,
    TIMELINE,
    EntityColumn,
    log_static_columns,
    make_chunks,
    scalar_rows,
    split_columns,
)
from upes_twin.viewer.info import INFO_DOCS, info_columns
from upes_twin.viewer.layout import APP_ID, blueprint
from upes_twin.viewer.marks import log_faults_and_trips, log_supervisor, log_supervisor_styles
from upes_twin.viewer.plots import AGGREGATION, ROW, run_plots
from upes_twin.viewer.scene3d import SceneLogger

#: Frame rate of the 3D view [Hz] (video rate); the plots keep every 200 Hz sample. In the bundled
#: scenarios no joint turns more than 0.8 deg between two frames (jump_elbow_pid, the fastest).
SCENE_RATE_HZ = 25.0
#: Simulated seconds between the callbacks of a recorded run that also streams (an ``on_chunk``
#: of :func:`run_recorded`); a run only recorded is called back once, before its first step.
RECORD_CHUNK_S = 0.5


def send_layout(
    rec: rr.RecordingStream, driven: list[str], duration_s: float | None = None
) -> None:
    """Send :func:`~upes_twin.viewer.layout.blueprint` (of a run of ``duration_s`` [s]) as the
    active and the default layout.

    Active, not only default: the viewer makes a default blueprint active only if no blueprint is
    active for the application id yet, and it activates an empty one, filled by its heuristics,
    as soon as it shows a recording whose blueprint has not arrived. A default-only blueprint is
    lost whenever the recording is shown before the blueprint is in (the web viewer loading a
    file or a live stream), and for good once the viewer has kept an earlier heuristic layout for
    ``upes_twin``. Sent before the data, so the views exist from the first frame.
    """
    rec.send_blueprint(blueprint(driven, duration_s), make_active=True, make_default=True)


def log_info(
    result: RunResult, rec: rr.RecordingStream, names: Sequence[str] = tuple(INFO_DOCS)
) -> None:
    """Log :func:`info_columns`, static; with the metrics, the injected faults and the
    supervisor's trips (:func:`~upes_twin.viewer.marks.log_faults_and_trips`)."""
    log_static_columns(rec, info_columns(result, names))
    if "metrics" in names:
        log_faults_and_trips(result, rec)


def _scene(result: RunResult, model: Any) -> SceneLogger:
    """A SceneLogger for ``model``: (MjModel, ModelIndex), an MjModel with joints named as JOINTS,
    or None for the model the run stepped (``result.plant``) or, without one, the run's model built
    from its wearer and load (compiled from its spec: the scene needs no ModelIndex, which costs a
    forward pass)."""
    import mujoco

    if model is None:
        model = result.plant
    if model is None:
        from upes_twin.plant.model import build_spec

        model = build_spec(result.params.wearer, result.params.load).compile()
    if isinstance(model, tuple):
        m, index = model
        return SceneLogger(
            m,
            index.qpos_adr,
            tendon_ids=getattr(index, "tendon_id", None),
            pma_geom_ids=getattr(index, "pma_geom_id", None),
        )
    adr = []
    for name in JOINTS:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ValueError(f"model has no joint named {name!r}; pass (model, index)")
        adr.append(int(model.jnt_qposadr[jid]))
    return SceneLogger(model, adr)


def _style_columns(result: RunResult) -> list[EntityColumn]:
    """Every plot's series names and colours, and the aggregation of the plots that have one
    (:data:`~upes_twin.viewer.plots.AGGREGATION`): one static row per plot entity (one
    ``SeriesLines.columns`` call for each)."""
    plots = run_plots(result, slice(0, 0))
    if not plots:
        return []
    paths = [path for path, _, _, _ in plots]
    names = [name for _, _, plot_names, _ in plots for name in plot_names]
    colors = [color for _, _, _, plot_colors in plots for color in plot_colors]
    columns = rr.SeriesLines.columns(names=names, colors=colors).partition(
        [len(plot_names) for _, _, plot_names, _ in plots]
    )
    out = split_columns(paths, columns)
    kinds = {
        path: AGGREGATION[path.rsplit("/", 1)[1]]
        for path in paths
        if path.rsplit("/", 1)[1] in AGGREGATION
    }
    if kinds:
        policy = rr.SeriesLines.columns(aggregation_policy=list(kinds.values()))
        out += split_columns(list(kinds), policy)
    return out


def log_static(
    result: RunResult,
    rec: rr.RecordingStream,
    *,
    model: Any = None,
    scene: bool = True,
    info: Sequence[str] = tuple(INFO_DOCS),
    send_blueprint: bool = True,
) -> SceneLogger | None:
    """What does not change over the run, all static: the info documents ``info`` (e.g. not yet
    the metrics, before they exist), series names and colours, the 3D geometry; first, with
    ``send_blueprint``, the twin's layout (:func:`send_layout`). Returns the scene logger to hand
    to :func:`log_chunk` (None without 3D).

    ``model``: (MjModel, ModelIndex), an MjModel, or None to build the run's model. If the model
    cannot be built the plots are still logged and a warning says why the 3D view is missing.
    """
    if send_blueprint:
        send_layout(rec, result.driven, float(result.scenario.duration_s))
    cols = info_columns(result, info) + _style_columns(result)
    log_supervisor_styles(result, rec)
    logger = None
    if scene:
        try:
            logger = _scene(result, model)
        except Exception as err:  # the plots are worth having without the 3D view
            warnings.warn(f"3D view skipped: {type(err).__name__}: {err}", stacklevel=2)
        else:
            cols += logger.static_columns()
    log_static_columns(rec, cols)
    return logger


def log_chunk(
    result: RunResult,
    rec: rr.RecordingStream,
    k0: int,
    k1: int,
    *,
    scene: SceneLogger | None = None,
) -> None:
    """Send samples ``k0:k1`` of every series (and of the 3D scene, if given).

    The series go first: they are most of the bytes, and Rerun encodes them on its own threads
    while the 3D frames, most of the Python work, are built.
    """
    n = len(result.t)
    k0, k1 = max(0, int(k0)), min(n, int(k1))
    if k1 <= k0:
        return
    cols = [
        (path, SCALARS, scalar_rows(values, k1 - k0))
        for path, values, _, _ in run_plots(result, slice(k0, k1))
    ]
    rr.send_chunks(
        make_chunks(cols, rr.TimeColumn(TIMELINE, duration=result.t[k0:k1])), recording=rec
    )
    log_supervisor(result, rec, k0, k1)
    if scene is not None:
        # The 3D view at SCENE_RATE_HZ, on the samples whose index is a multiple of the stride
        # (so chunks of any size give the same frames).
        stride = (
            max(1, round(1.0 / (SCENE_RATE_HZ * float(result.t[1] - result.t[0])))) if n > 1 else 1
        )
        ks = np.arange(-(-k0 // stride) * stride, k1, stride)
        obs = result.observation[ks]
        scene.log_frames(
            rec, result.t[ks], obs[:, ROW["joint_angle_rad"], :], obs[:, ROW["pressure_bar"], :]
        )


def log_run(
    result: RunResult,
    rec: rr.RecordingStream,
    *,
    chunk_s: float | None = None,
    model: Any = None,
    scene: bool = True,
    send_blueprint: bool = False,
) -> None:
    """Send a whole run; with ``chunk_s`` in chunks of that many simulated seconds (live mode).

    ``model`` as for :func:`log_static`; ``scene=False`` leaves out the 3D view;
    ``send_blueprint`` also sends the layout (:func:`send_layout`).
    """
    logger = log_static(result, rec, model=model, scene=scene, send_blueprint=send_blueprint)
    n = len(result.t)
    if chunk_s is None or n < 2:
        step = n
    else:
        if not chunk_s > 0:
            raise ConfigError(f"chunk_s: must be > 0 s (got {chunk_s})")
        step = max(1, round(chunk_s / float(result.t[1] - result.t[0])))
    for k0 in range(0, n, max(step, 1)):
        log_chunk(result, rec, k0, k0 + step, scene=logger)


#: The info documents known when the run starts.
_BEFORE_METRICS = ("scenario", "params")


class RunRecorder:
    """Records a run into an .rrd file, started with the run and finished when it ends.

    ``run(..., on_chunk=recorder.on_chunk)``, then ``recorder.finish(result)``; or
    :func:`run_recorded`. The constructor opens the file and sends the layout of the ``driven``
    joints (:func:`send_layout`); the first :meth:`on_chunk` (``run`` calls it before the first
    step) sends the static parts with the scenario and parameter documents, which Rerun encodes
    and writes on its own threads while the run goes on. :meth:`finish` sends the samples (the
    series first: most of the bytes, encoded while the 3D frames are built), then the metrics
    document.

    The samples are not sent while the run goes on: measured on 2 cores, sending them in 2.5, 5,
    10 or 15 s pieces is no faster. The Python that builds a piece costs the same during the run
    as after it (Rerun's threads on the other core do not slow the loop, measured).

    The data goes to a temporary file next to ``path`` that replaces ``path`` only in
    :meth:`finish`, so an existing recording is never left half-written: :meth:`abort`, or an
    exception out of a ``with`` block, removes the temporary file and leaves ``path`` as it was.
    ``model`` and ``scene`` as for :func:`log_static`; ``duration_s``: the run's length [s], where
    the plots' time axes end.
    """

    def __init__(
        self,
        path: str | Path,
        driven: list[str],
        *,
        model: Any = None,
        scene: bool = True,
        duration_s: float | None = None,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        self._model, self._with_scene = model, scene
        self._started = False
        self._scene: SceneLogger | None = None
        self._rec = rr.RecordingStream(APP_ID)
        try:
            self._rec.save(self._tmp)
            send_layout(self._rec, list(driven), duration_s)
        except BaseException:
            self.abort()
            raise

    def __enter__(self) -> RunRecorder:
        return self

    def __exit__(self, exc_type: type | None, exc: BaseException | None, tb: Any) -> None:
        if exc_type is not None:
            self.abort()

    def on_chunk(self, result: RunResult, k0: int, k1: int) -> None:
        """A run's ``on_chunk``: the first call sends the static parts (the scenario, the series'
        names, the 3D geometry: all known once the run has its model)."""
        if not self._started:
            self._rec.send_recording_name(result.scenario.name)
            self._scene = log_static(
                result,
                self._rec,
                model=self._model,
                scene=self._with_scene,
                info=_BEFORE_METRICS,
                send_blueprint=False,
            )
            # Rerun's batcher holds logged rows until its next tick (measured: 0.25-0.5 s), after
            # a 20 s run has ended: start their encoding now, on Rerun's threads, without waiting.
            self._rec.flush(timeout_sec=0)
            self._started = True

    def finish(self, result: RunResult) -> Path:
        """Send the samples and the info documents, close the file and move it to ``path``."""
        n = len(result.t)
        self.on_chunk(result, 0, n)
        log_chunk(result, self._rec, 0, n, scene=self._scene)
        log_info(result, self._rec, ["metrics"])
        self._rec.flush()
        self._rec.disconnect()
        move_into_place(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Stop recording and remove the temporary file; ``path`` is left as it was."""
        self._rec.disconnect()
        self._tmp.unlink(missing_ok=True)


def run_recorded(
    scn: Scenario,
    where: Path | None,
    path: str | Path,
    *,
    on_chunk: Callable[[RunResult, int, int], None] | None = None,
    chunk_s: float = RECORD_CHUNK_S,
    model: Any = None,
    scene: bool = True,
    **run_kwargs: Any,
) -> RunResult:
    """:func:`upes_twin.sim.simulation.run` recorded into the .rrd ``path`` by a
    :class:`RunRecorder`
    (what ``upes-twin run --save`` does). ``on_chunk`` (e.g. a live stream) is called too, every
    ``chunk_s`` simulated seconds (without one, the run is not cut into chunks); ``run_kwargs``
    go to ``run``. On any error ``path`` is left as
    it was.
    """
    from upes_twin.sim.simulation import run

    driven = [j.name for j in scn.joint]
    if on_chunk is None:
        # The recorder needs only the call before the first step (the static parts); each
        # further callback would end a compiled span of the run (about 0.5 ms each).
        chunk_s = scn.duration_s
    with RunRecorder(path, driven, model=model, scene=scene, duration_s=scn.duration_s) as recorder:

        def callback(result: RunResult, k0: int, k1: int) -> None:
            if on_chunk is not None:
                on_chunk(result, k0, k1)
            recorder.on_chunk(result, k0, k1)

        result = run(scn, where, on_chunk=callback, chunk_s=chunk_s, **run_kwargs)
        recorder.finish(result)
    return result


def save_run(result: RunResult, path: str | Path, *, model: Any = None, scene: bool = True) -> Path:
    """Write a finished run with its blueprint to an .rrd file, headless (as :class:`RunRecorder`
    does, so never leaving ``path`` half-written)."""
    end_s = float(result.t[-1]) if len(result.t) > 1 else None
    with RunRecorder(path, result.driven, model=model, scene=scene, duration_s=end_s) as recorder:
        return recorder.finish(result)
