"""Reading recordings back: checking a file, its series and blueprint; opening it in the viewer."""

from __future__ import annotations

import os
import subprocess
import sys
import uuid
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np
import pyarrow as pa
import rerun as rr

from upes_twin.errors import ConfigError
from upes_twin.viewer.columns import TIMELINE
from upes_twin.viewer.plots import PLOT_SERIES

#: Port of the web viewer started by ``replay(..., web=True)`` (rerun's default).
WEB_VIEWER_PORT = 9090
#: Port of the gRPC server the web viewer reads the recording from (rerun's default).
GRPC_PORT = 9876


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


def web_viewer_url() -> str:
    """The address that opens ``replay(..., web=True)``'s recording: the web viewer told where its
    gRPC server is (the bare address opens the viewer's welcome page, with no recording)."""
    proxy = f"rerun+http://localhost:{GRPC_PORT}/proxy"
    return f"http://localhost:{WEB_VIEWER_PORT}/?url={quote(proxy, safe='')}"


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
            f"serving {path}: open {web_viewer_url()} (Ctrl-C to stop); from "
            f"another machine: ssh -L {WEB_VIEWER_PORT}:localhost:{WEB_VIEWER_PORT} "
            f"-L {GRPC_PORT}:localhost:{GRPC_PORT} HOST",
            flush=True,
        )
    elif not _has_display():
        print(
            f"no display: copy {path} to a machine with a display and run `rerun {path}`, "
            f"or run `upes-twin replay {path} --web` and open the address it prints"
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


def blueprint_views(path: str | Path) -> list[tuple[str, str, str]]:
    """The views of a recording's blueprint, depth first from its root container: (name, class,
    origin) each, e.g. ``("UPES", "3D", "/world")``; ConfigError if the file has no blueprint."""
    try:
        reader = rr.chunk.RrdReader(path)
        stores = reader.blueprints()
        if not stores:
            raise ConfigError(f"{path}: no blueprint in the recording")
        rows: dict[str, dict[str, Any]] = {}
        for chunk in reader.stream(store=stores[-1]):
            rb = chunk.to_record_batch()
            row = rows.setdefault(str(chunk.entity_path).strip("/"), {})
            for name in rb.schema.names:
                if ":" in name:
                    row[name.split(":", 1)[1]] = rb.column(name)[rb.num_rows - 1].as_py()
    except (RuntimeError, OSError, ValueError) as err:
        raise ConfigError(f"{path}: cannot read: {err}") from None

    def walk(entity: str) -> list[tuple[str, str, str]]:
        row = rows.get(entity, {})
        if entity.startswith("view/"):
            return [
                tuple(
                    (row.get(k) or [""])[0]
                    for k in ("display_name", "class_identifier", "space_origin")
                )
            ]
        return [view for item in row.get("contents") or [] for view in walk(item)]

    root = (rows.get("viewport", {}).get("root_container") or [None])[0]
    if root is None:
        raise ConfigError(f"{path}: the blueprint has no root container")
    return walk(f"container/{uuid.UUID(bytes=bytes(root))}")
