"""A run in Rerun: the paper's three panels per driven joint, the device in 3D, and its setup.

Everything time-varying is sent column-wise on the ``sim_time`` timeline (simulated seconds):
the columns of all entities in one Arrow record batch that Rerun splits into one chunk per entity
(:func:`upes_twin.viewer.scene3d.make_chunks`, the columnar path of ``send_columns``), one
``send_chunks`` per range of samples; never one ``rr.log`` per sample. The static parts are
logged once, one ``rec.log`` per entity (the recording's batcher thread builds their chunks).

One entity per plot (units in each series' name); a plot of several series is one entity whose
rows hold one scalar per series. Per driven joint ``<joint>``:

- ``/plots/<joint>/force``: desired, measured (load cell, what the controller sees) and true
  (cable tension) [N], in the order of ``PLOT_SERIES``: panel (a) of Figs. 8-15;
- ``/plots/<joint>/error`` = desired - measured [N]: panel (b);
- ``/plots/<joint>/voltage``, regulator input [V]: panel (c);
- ``/plots/<joint>/controller``: the controller's internal signals, in the order of its
  ``SIGNALS``.

The plant of every driven joint, one series per joint (named after it) in the order of the run's
driven joints: ``/plots/pressure`` (PMA) [bar], ``/plots/contraction`` (PMA) [-] and
``/plots/angle``, the true and the measured (encoder) angle of each joint [deg].

The device is under ``/world`` (see :mod:`upes_twin.viewer.scene3d`); ``/info/scenario``,
``/info/params`` and ``/info/metrics`` are static markdown documents, so a recording explains
itself.

A run loop can stream while it runs: :func:`log_static` once, then :func:`log_chunk` for each new
range of samples (e.g. every 0.1 s of simulated time; ``log_chunk`` reads only rows ``k0:k1`` of
the result's arrays, so a RunResult around preallocated arrays works), then :func:`log_info` once
the metrics are known. :class:`RunRecorder` writes an .rrd file started with the run
(:func:`run_recorded`, ``upes-twin run --save``): Rerun encodes and writes on its own threads, so
what it sends is written on the second core while Python goes on. :func:`save_run` records a
finished run the same way.
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from upes_twin.errors import ConfigError
from upes_twin.files import move_into_place
from upes_twin.joints import JOINTS
from upes_twin.plant.twin import OBSERVATION
from upes_twin.sim.scenario import Scenario
from upes_twin.sim.simulation import RunResult
from upes_twin.viewer.scene3d import (
    TIMELINE,
    EntityColumn,
    SceneLogger,
    archetype_columns,
    log_static_columns,
    make_chunks,
    split_columns,
)

APP_ID = "upes_twin"
WORLD = "/world"
#: Port of the web viewer started by ``replay(..., web=True)`` (rerun's default).
WEB_VIEWER_PORT = 9090
#: Port of the gRPC server the web viewer reads the recording from (rerun's default).
GRPC_PORT = 9876
#: The first eight colours (RGB) of matplotlib's tab10 palette, the plots' colours.
TAB10 = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
)
#: Series colours (RGB): desired, measured, true force; error; voltage.
COLORS = {
    "desired": (40, 40, 40),
    "measured": TAB10[0],
    "true": TAB10[1],
    "error": TAB10[3],
    "voltage": TAB10[2],
}
#: Colour of each joint (in the order of JOINTS) in the plots that show every driven joint
#: (pressure, contraction, angle); its encoder angle is drawn lighter.
JOINT_COLORS = TAB10[:4]

_ROW = {name: i for i, name in enumerate(OBSERVATION)}


#: Frame rate of the 3D view [Hz] (video rate); the plots keep every 200 Hz sample. In the bundled
#: scenarios no joint turns more than 0.8 deg between two frames (jump_elbow_pid, the fastest).
SCENE_RATE_HZ = 25.0
#: Simulated seconds between the run's callbacks while recording (:func:`run_recorded`).
RECORD_CHUNK_S = 0.5
#: The component of a scalar series (its descriptor; the values are built directly in Arrow).
_SCALARS = next(iter(rr.Scalars.columns(scalars=[0.0]))).descriptor


def plot_path(joint: str, *parts: str) -> str:
    """Entity path of a joint's plot, e.g. ``plot_path("left_elbow", "force")``."""
    return "/".join(["/plots", joint, *parts])


#: Short names of the series of a joint's force plot, in the order of its scalars; every other
#: series is named by its label without the unit (``"left_elbow encoder"`` of ``/plots/angle``).
PLOT_SERIES = {"force": ("desired", "measured", "true")}
#: The plots of every driven joint, ``/plots/<name>``, and the titles of their views.
EVERY_JOINT_PLOTS = {
    "pressure": "PMA pressure [bar]",
    "contraction": "PMA contraction [-]",
    "angle": "joint angle [deg]",
}
#: Colours of a controller's signals, in the order of its ``SIGNALS`` (cycled).
SIGNAL_COLORS = TAB10


def _lighter(color: tuple[int, int, int]) -> tuple[int, int, int]:
    """``color`` halfway to white."""
    r, g, b = color
    return ((r + 255) // 2, (g + 255) // 2, (b + 255) // 2)


#: A plot: entity path, the values of each of its series, their names with units, their colours.
Plot = tuple[str, list[np.ndarray], list[str], list[tuple[int, int, int]]]


def _series(result: RunResult, joint: str, rows: slice = slice(None)) -> list[Plot]:
    """One driven joint's plots over samples ``rows``. A plot of several series is one entity
    whose rows hold one scalar per series (what Rerun draws as several lines)."""
    j = JOINTS.index(joint)
    obs = result.observation[rows]
    desired = result.desired[rows, j, 0]
    measured = obs[:, _ROW["measured_force_N"], j]
    out = [
        (
            plot_path(joint, "force"),
            [desired, measured, obs[:, _ROW["cable_tension_N"], j]],
            ["desired [N]", "measured (load cell) [N]", "true cable tension [N]"],
            [COLORS["desired"], COLORS["measured"], COLORS["true"]],
        ),
        (
            plot_path(joint, "error"),
            [desired - measured],
            ["error = desired - measured [N]"],
            [COLORS["error"]],
        ),
        (
            plot_path(joint, "voltage"),
            [result.voltage[rows, j]],
            ["regulator voltage [V]"],
            [COLORS["voltage"]],
        ),
    ]
    names = list(result.signal_names.get(joint, ()))
    sig = result.signals.get(joint)
    if names and sig is not None:
        colors = [SIGNAL_COLORS[i % len(SIGNAL_COLORS)] for i in range(len(names))]
        out.append(
            (
                plot_path(joint, "controller"),
                [sig[rows, i] for i in range(len(names))],
                names,
                colors,
            )
        )
    return out


def _every_joint_series(result: RunResult, rows: slice = slice(None)) -> list[Plot]:
    """The plots of every driven joint over samples ``rows``: a series per joint, named after it,
    in its colour (its encoder angle lighter)."""
    if not result.driven:
        return []
    obs = result.observation[rows]
    joints = [(name, JOINTS.index(name)) for name in result.driven]
    colors = [JOINT_COLORS[j] for _, j in joints]
    true, encoder = _ROW["joint_angle_rad"], _ROW["measured_angle_rad"]
    return [
        (
            "/plots/pressure",
            [obs[:, _ROW["pressure_bar"], j] for _, j in joints],
            [f"{name} [bar]" for name, _ in joints],
            colors,
        ),
        (
            "/plots/contraction",
            [obs[:, _ROW["contraction"], j] for _, j in joints],
            [f"{name} [-]" for name, _ in joints],
            colors,
        ),
        (
            "/plots/angle",
            [np.degrees(obs[:, row, j]) for _, j in joints for row in (true, encoder)],
            [label for name, _ in joints for label in (f"{name} [deg]", f"{name} encoder [deg]")],
            [shade for c in colors for shade in (c, _lighter(c))],
        ),
    ]


def _plots(result: RunResult, rows: slice = slice(None)) -> list[Plot]:
    """Every plot of a run over samples ``rows``: each driven joint's, then every joint's."""
    own = [plot for joint in result.driven for plot in _series(result, joint, rows)]
    return own + _every_joint_series(result, rows)


# -- blueprint ---------------------------------------------------------------------------------
def blueprint(driven: list[str]) -> rrb.Blueprint:
    """One row per driven joint with the paper's panels (a) force, (b) error, (c) voltage; on the
    right the 3D view above tabs with the info documents, the PMAs' pressure and contraction and
    the joint angles of every driven joint in one plot each, and each joint's controller signals.
    """
    rows = [
        rrb.Horizontal(
            rrb.TimeSeriesView(origin=plot_path(joint, "force"), name=f"{joint} (a) force [N]"),
            rrb.TimeSeriesView(
                origin=plot_path(joint, "error"), name=f"{joint} (b) control error [N]"
            ),
            rrb.TimeSeriesView(
                origin=plot_path(joint, "voltage"), name=f"{joint} (c) regulator voltage [V]"
            ),
            name=joint,
        )
        for joint in driven
    ]

    plant = rrb.Vertical(
        *(
            rrb.TimeSeriesView(origin=f"/plots/{plot}", name=title)
            for plot, title in EVERY_JOINT_PLOTS.items()
        ),
        name="PMAs and joints",
    )
    controllers = [
        rrb.TimeSeriesView(
            origin=plot_path(joint, "controller"), name=f"{joint} controller signals"
        )
        for joint in driven
    ]
    info = [
        rrb.TextDocumentView(origin=f"/info/{k}", name=k) for k in ("scenario", "metrics", "params")
    ]
    plots = rrb.Vertical(*rows, name="Figs. 8-15: (a) force, (b) error, (c) voltage")
    right = rrb.Vertical(
        rrb.Spatial3DView(origin=WORLD, name="UPES"),
        rrb.Tabs(*info, plant, *controllers),
        row_shares=[3, 2],
    )
    return rrb.Blueprint(
        rrb.Horizontal(plots, right, column_shares=[3, 2]),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=False,
    )


# -- info documents ----------------------------------------------------------------------------
def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if value is None:
        return "-"
    return str(value).replace("|", "\\|")


def _flatten(data: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out = []
    for key, value in data.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.extend(_flatten(value, name + "."))
        else:
            out.append((name, value))
    return out


def _table(header: list[str], rows: list[list[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def _trajectory(segments: list[Mapping[str, Any]]) -> str:
    return "; ".join(
        " ".join(
            f"{k}={_fmt(v)}" if k != "kind" else str(v) for k, v in seg.items() if v is not None
        )
        for seg in segments
    )


def scenario_markdown(result: RunResult) -> str:
    """The scenario, the driven joints with controller and trajectory, and the gains."""
    scn = result.scenario.model_dump()
    top = [
        [k, v]
        for k, v in scn.items()
        if k not in ("description", "joint", "disturbance", "overrides", "sweep", "paper")
    ]
    text = [f"# {scn['name']}", "", scn.get("description") or "", ""]
    text.append(_table(["field", "value"], top))
    text += [
        "",
        "## Driven joints",
        "",
        _table(
            ["joint", "controller", "trajectory [N]"],
            [
                [
                    j["name"],
                    result.controllers.get(j["name"], j["controller"]),
                    _trajectory(j["trajectory"]),
                ]
                for j in scn["joint"]
            ],
        ),
    ]
    gains = sorted({g for gj in result.gains.values() for g in gj})
    if gains:
        text += [
            "",
            "## Gains",
            "",
            _table(
                ["gain", *result.driven],
                [[g, *(result.gains.get(j, {}).get(g) for j in result.driven)] for g in gains],
            ),
        ]
    if scn["disturbance"]:
        text += [
            "",
            "## Disturbances",
            "",
            _table(list(scn["disturbance"][0]), [list(d.values()) for d in scn["disturbance"]]),
        ]
    if scn["overrides"]:
        text += [
            "",
            "## Overrides",
            "",
            _table(["parameter", "value"], [list(kv) for kv in scn["overrides"].items()]),
        ]
    return "\n".join(text) + "\n"


def params_markdown(result: RunResult) -> str:
    """Every plant parameter of the run as a dotted-name table."""
    return (
        "# Plant parameters\n\n"
        + _table(["parameter", "value"], [list(kv) for kv in _flatten(result.params.model_dump())])
        + "\n"
    )


def metrics_markdown(result: RunResult) -> str:
    """Metrics per driven joint (and the paper's values when the scenario lists them)."""
    if not result.metrics:
        return "# Metrics\n\n(computed at the end of the run)\n"
    names = sorted({k for m in result.metrics.values() for k in m})
    text = [
        "# Metrics",
        "",
        _table(
            ["metric", *result.metrics],
            [[k, *(m.get(k) for m in result.metrics.values())] for k in names],
        ),
    ]
    paper = result.scenario.paper
    if paper:
        text += ["", "## Published values", "", _table(["key", "value"], _flatten(paper))]
    return "\n".join(text) + "\n"


#: The info documents, ``/info/<name>``, and what writes each.
INFO_DOCS = {"scenario": scenario_markdown, "params": params_markdown, "metrics": metrics_markdown}


def info_columns(result: RunResult, names: Sequence[str] = tuple(INFO_DOCS)) -> list[EntityColumn]:
    """The info documents ``names`` (all by default) as static markdown at ``/info/<name>``."""
    return [
        col
        for name in names
        for col in archetype_columns(
            f"/info/{name}", rr.TextDocument(INFO_DOCS[name](result), media_type="text/markdown")
        )
    ]


def log_info(
    result: RunResult, rec: rr.RecordingStream, names: Sequence[str] = tuple(INFO_DOCS)
) -> None:
    """Log :func:`info_columns`, static."""
    log_static_columns(rec, info_columns(result, names))


# -- logging a run -----------------------------------------------------------------------------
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
    """Every plot's series names and colours: one static row per plot entity (one
    ``SeriesLines.columns`` call for all of them)."""
    plots = _plots(result, slice(0, 0))
    if not plots:
        return []
    paths = [path for path, _, _, _ in plots]
    names = [name for _, _, plot_names, _ in plots for name in plot_names]
    colors = [color for _, _, _, plot_colors in plots for color in plot_colors]
    columns = rr.SeriesLines.columns(names=names, colors=colors).partition(
        [len(plot_names) for _, _, plot_names, _ in plots]
    )
    return split_columns(paths, columns)


def log_static(
    result: RunResult,
    rec: rr.RecordingStream,
    *,
    model: Any = None,
    scene: bool = True,
    info: Sequence[str] = tuple(INFO_DOCS),
) -> SceneLogger | None:
    """What does not change over the run, all static: the info documents ``info`` (e.g. not yet
    the metrics, before they exist), series names and colours, the 3D geometry. Returns the scene
    logger to hand to :func:`log_chunk` (None without 3D).

    ``model``: (MjModel, ModelIndex), an MjModel, or None to build the run's model. If the model
    cannot be built the plots are still logged and a warning says why the 3D view is missing.
    """
    cols = info_columns(result, info) + _style_columns(result)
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


def _scalar_rows(values: list[np.ndarray], rows: int) -> pa.Array:
    """``rows`` rows of ``Scalars:scalars``, each with one value of every series in ``values``."""
    k = len(values)
    flat = values[0] if k == 1 else np.column_stack(values).reshape(-1)
    offsets = pa.array(np.arange(0, rows * k + 1, k, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, pa.array(flat, pa.float64()))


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
        (path, _SCALARS, _scalar_rows(values, k1 - k0))
        for path, values, _, _ in _plots(result, slice(k0, k1))
    ]
    rr.send_chunks(
        make_chunks(cols, rr.TimeColumn(TIMELINE, duration=result.t[k0:k1])), recording=rec
    )
    if scene is not None:
        # The 3D view at SCENE_RATE_HZ, on the samples whose index is a multiple of the stride
        # (so chunks of any size give the same frames).
        stride = (
            max(1, round(1.0 / (SCENE_RATE_HZ * float(result.t[1] - result.t[0])))) if n > 1 else 1
        )
        ks = np.arange(-(-k0 // stride) * stride, k1, stride)
        obs = result.observation[ks]
        scene.log_frames(
            rec, result.t[ks], obs[:, _ROW["joint_angle_rad"], :], obs[:, _ROW["pressure_bar"], :]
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
    ``send_blueprint`` also sends :func:`blueprint` (the CLI passes it to ``rr.script_setup``).
    """
    if send_blueprint:
        rec.send_blueprint(blueprint(result.driven), make_active=True, make_default=True)
    logger = log_static(result, rec, model=model, scene=scene)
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
    :func:`run_recorded`. The constructor opens the file; the first :meth:`on_chunk` (``run``
    calls it before the first step) sends the static parts with the scenario and parameter
    documents, which Rerun encodes and writes on its own threads while the run goes on.
    :meth:`finish` sends the samples (the series first: most of the bytes, encoded while the 3D
    frames are built), then the blueprint and the metrics document.

    The samples are not sent while the run goes on: measured on 2 cores, sending them in 2.5, 5,
    10 or 15 s pieces is no faster. The Python that builds a piece costs the same during the run
    as after it (Rerun's threads on the other core do not slow the loop, measured).

    The data goes to a temporary file next to ``path`` that replaces ``path`` only in
    :meth:`finish`, so an existing recording is never left half-written: :meth:`abort`, or an
    exception out of a ``with`` block, removes the temporary file and leaves ``path`` as it was.
    ``model`` and ``scene`` as for :func:`log_static`.
    """

    def __init__(
        self, path: str | Path, driven: list[str], *, model: Any = None, scene: bool = True
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        self._model, self._with_scene, self._driven = model, scene, list(driven)
        self._started = False
        self._scene: SceneLogger | None = None
        self._rec = rr.RecordingStream(APP_ID)
        try:
            self._rec.save(self._tmp)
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
                result, self._rec, model=self._model, scene=self._with_scene, info=_BEFORE_METRICS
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
        # Built while Rerun encodes the samples; the viewer takes it as the default wherever it
        # is in the file.
        self._rec.send_blueprint(blueprint(self._driven), make_active=False, make_default=True)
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
    ``chunk_s`` simulated seconds; ``run_kwargs`` go to ``run``. On any error ``path`` is left as
    it was.
    """
    from upes_twin.sim.simulation import run

    with RunRecorder(path, [j.name for j in scn.joint], model=model, scene=scene) as recorder:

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
    with RunRecorder(path, result.driven, model=model, scene=scene) as recorder:
        return recorder.finish(result)


# -- files -------------------------------------------------------------------------------------
def _rerun_cmd() -> list[str]:
    """The rerun CLI next to this interpreter, else ``python -m rerun``."""
    exe = Path(sys.executable).with_name("rerun.exe" if os.name == "nt" else "rerun")
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", "rerun"]


def verify_rrd(path: str | Path) -> None:
    """Check a recording with ``rerun rrd verify``; ConfigError with one line if it is not valid.

    Both the exit code and the text "1 file verified" count: a file that is not an .rrd at all
    exits 0 with "0 files verified".
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: file not found")
    try:
        proc = subprocess.run(
            [*_rerun_cmd(), "rrd", "verify", str(path)],
            capture_output=True,
            text=True,
            stdin=subprocess.DEVNULL,
            timeout=600,
        )
    except (OSError, subprocess.TimeoutExpired) as err:
        raise ConfigError(f"{path}: could not run `rerun rrd verify`: {err}") from None
    out = f"{proc.stdout}\n{proc.stderr}"
    if proc.returncode == 0 and "1 file verified" in out:
        return
    lines = [line.strip() for line in out.splitlines() if line.strip()]
    reason = next(
        (line for line in reversed(lines) if "rror" in line and "verified" not in line), None
    ) or next(
        (line for line in reversed(lines) if "verified" in line), f"exit code {proc.returncode}"
    )
    if "0 files verified" in reason:
        reason = "not a Rerun recording (rerun rrd verify: 0 files verified)"
    raise ConfigError(f"{path}: invalid recording: {reason}")


def _series_keys(reader: rr.chunk.RrdReader, entity: str) -> tuple[str, ...]:
    """The names ``read_series`` picks a plot's series by: ``PLOT_SERIES``, else the recorded
    labels without their units."""
    short = PLOT_SERIES.get(entity.rstrip("/").rsplit("/", 1)[-1])
    if short:
        return short
    for chunk in reader.stream().filter(
        content=entity, is_static=True, components="SeriesLines:names"
    ):
        labels = chunk.to_record_batch().column("SeriesLines:names")[0].as_py() or []
        return tuple(label.rsplit(" [", 1)[0] for label in labels)
    return ()


def read_series(
    path: str | Path, entity: str, series: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and values of a plot in a recording: (n,) and (n,), or (n, k) for a plot of k
    series; ``series`` picks one: a short name of ``PLOT_SERIES`` (``"measured"`` of a ``force``
    plot) or a series' label without its unit (``"left_elbow encoder"`` of ``/plots/angle``).
    """
    try:
        reader = rr.chunk.RrdReader(path)
        keys = _series_keys(reader, entity) if series is not None else ()
        chunks = list(
            reader.stream().filter(content=entity, is_static=False, components="Scalars:scalars")
        )
    except (RuntimeError, OSError, ValueError) as err:
        raise ConfigError(f"{path}: cannot read: {err}") from None
    column = None
    if series is not None:
        if series not in keys:
            raise ConfigError(
                f"{entity}: no series {series!r} (allowed: {', '.join(keys) or 'none'})"
            )
        column = keys.index(series)
    times, values = [], []
    for chunk in chunks:
        rb = chunk.to_record_batch()
        if TIMELINE not in rb.schema.names:
            continue
        times.append(rb.column(TIMELINE).cast(pa.int64()).to_numpy(zero_copy_only=False))
        col = rb.column("Scalars:scalars")
        lengths = np.diff(col.offsets.to_numpy())
        flat = col.flatten().to_numpy(zero_copy_only=False)
        k = int(lengths[0]) if lengths.size else 1
        if not np.all(lengths == k):
            raise ConfigError(f"{path}: {entity}: rows of different widths")
        values.append(flat.reshape(-1, k) if k > 1 else flat)
    if not times:
        raise ConfigError(f"{path}: no scalar series at {entity}")
    t = np.concatenate(times)
    v = np.concatenate(values)
    if column is not None:
        if v.ndim == 2 and column < v.shape[1]:
            v = v[:, column]
        elif not (v.ndim == 1 and column == 0):
            raise ConfigError(f"{path}: {entity}: no column for series {series!r}")
    order = np.argsort(t, kind="stable")
    return t[order] / 1e9, v[order]


def _has_display() -> bool:
    if not sys.platform.startswith("linux"):
        return True  # macOS and Windows always have a desktop when a user runs this
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def replay(path: str | Path, web: bool = False) -> int:
    """Open a recording in the Rerun viewer (``web``: the web viewer on localhost).

    Without a display and without ``web``, prints how to view the file and returns 0. Returns the
    exit code for the CLI; never raises for a viewer that cannot start.
    """
    path = Path(path)
    if not path.is_file():
        print(f"{path}: file not found", file=sys.stderr)
        return 1
    if web:
        cmd = [
            *_rerun_cmd(),
            "--web-viewer",
            "--bind",
            "127.0.0.1",
            "--web-viewer-port",
            str(WEB_VIEWER_PORT),
            "--port",
            str(GRPC_PORT),
            str(path),
        ]
        print(
            f"serving {path} at http://localhost:{WEB_VIEWER_PORT} (Ctrl-C to stop); from "
            f"another machine: ssh -L {WEB_VIEWER_PORT}:localhost:{WEB_VIEWER_PORT} "
            f"-L {GRPC_PORT}:localhost:{GRPC_PORT} HOST",
            flush=True,
        )
    elif not _has_display():
        print(
            f"no display: copy {path} to a machine with a display and run `rerun {path}`, "
            f"or run `upes-twin replay {path} --web` and open "
            f"http://localhost:{WEB_VIEWER_PORT}"
        )
        return 0
    else:
        cmd = [*_rerun_cmd(), str(path)]
    try:
        return subprocess.run(cmd, stdin=subprocess.DEVNULL).returncode
    except KeyboardInterrupt:
        return 0
    except OSError as err:
        print(
            f"could not start the Rerun viewer ({err}); run `rerun {path}` yourself",
            file=sys.stderr,
        )
        return 1


__all__ = [
    "PLOT_SERIES",
    "RunRecorder",
    "blueprint",
    "info_columns",
    "log_chunk",
    "log_info",
    "log_run",
    "log_static",
    "plot_path",
    "read_series",
    "replay",
    "run_recorded",
    "save_run",
    "verify_rrd",
]
