"""Rerun's columns built directly in Arrow, and the record batches that carry them.

Everything time-varying goes to Rerun column-wise: the columns of all entities in one Arrow record
batch, each field tagged with Rerun's metadata (``rerun:kind``, ``rerun:entity_path``,
``rerun:component``, ...), that Rerun splits into one chunk per entity (:func:`make_chunks`: the
columnar path of ``send_columns`` with one conversion for all entities instead of one per entity).
Static data (one row per entity) goes through :func:`log_static_columns`. The builders here
(:func:`scalar_rows`, :func:`strip_rows`) make the Arrow arrays of Rerun's components without
Rerun's per-element Python converters.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import rerun as rr
from rerun.chunk import Chunk

#: The timeline of every time-varying column: simulated time [s].
TIMELINE = "sim_time"

#: One component column of one entity: (entity path, component descriptor, its rows as an Arrow
#: list array, one list per row).
EntityColumn = tuple[str, rr.ComponentDescriptor, pa.Array]


def archetype_columns(path: str, archetype: rr.AsComponents) -> list[EntityColumn]:
    """``archetype`` as one row per component: what ``rec.log(path, archetype)`` sends."""
    out = []
    for batch in archetype.as_component_batches():
        values = batch.as_arrow_array()
        offsets = pa.array([0, len(values)], type=pa.int32())
        out.append((path, batch.component_descriptor(), pa.ListArray.from_arrays(offsets, values)))
    return out


def split_columns(
    paths: Sequence[str], columns: Iterable[rr.ComponentColumn], rows: int = 1
) -> list[EntityColumn]:
    """Columns of ``len(paths) * rows`` rows (one ``Archetype.columns`` call for many entities) as
    ``rows`` consecutive rows of each path in turn."""
    out = []
    for col in columns:
        array = col.as_arrow_array()
        out += [(p, col.descriptor, array.slice(i * rows, rows)) for i, p in enumerate(paths)]
    return out


def make_chunks(columns: Sequence[EntityColumn], time: rr.TimeColumn) -> list[Chunk]:
    """One chunk per entity of ``columns`` on ``time``; every column has as many rows as ``time``.

    The columns go into one Arrow record batch that Rerun splits by entity: the columnar path of
    ``send_columns``, with one conversion for all entities instead of one per entity (a fifth of
    the cost for the plots' 56 series).
    """
    name = time.timeline_name()
    index = {"rerun:kind": "index", "rerun:index_name": name}
    fields = [pa.field(name, pa.duration("ns"), metadata=index)]
    arrays = [time.as_arrow_array()]
    for path, desc, array in columns:
        meta = {"rerun:kind": "data", "rerun:entity_path": path, "rerun:component": desc.component}
        if desc.archetype:
            meta["rerun:archetype"] = desc.archetype
        if desc.component_type:
            meta["rerun:component_type"] = desc.component_type
        fields.append(pa.field(f"{path}:{desc.component}", array.type, metadata=meta))
        arrays.append(array)
    batch = pa.RecordBatch.from_arrays(arrays, schema=pa.schema(fields))
    return Chunk.from_record_batch(batch, index=name)


def log_static_columns(rec: rr.RecordingStream, columns: Sequence[EntityColumn]) -> None:
    """Log one-row ``columns`` as static data, one ``rec.log`` per entity.

    For static data this is cheaper than :func:`make_chunks`: the recording stream's batcher
    thread builds the chunks.
    """
    by_path: dict[str, list[rr.DescribedComponentBatch]] = {}
    for path, desc, rows in columns:
        values = _Values(_row_values(rows))
        by_path.setdefault(path, []).append(rr.DescribedComponentBatch(values, desc))
    for path, batches in by_path.items():
        rec.log(path, batches, static=True)


def _row_values(rows: pa.ListArray) -> pa.Array:
    """The values of a one-row list array, sliced from its child (``flatten`` would import
    ``pyarrow.compute``, about 20 ms the first time in a process)."""
    offsets = rows.offsets
    start = offsets[0].as_py()
    return rows.values.slice(start, offsets[len(offsets) - 1].as_py() - start)


@dataclass(frozen=True)
class _Values:
    """An Arrow array as a component batch (what :class:`rr.DescribedComponentBatch` wraps)."""

    array: pa.Array

    def as_arrow_array(self) -> pa.Array:
        return self.array


#: The strips column of ``LineStrips3D``: its descriptor and Arrow type, built from Rerun's own.
STRIPS = next(iter(rr.LineStrips3D.columns(strips=[np.zeros((2, 3))])))
STRIPS_TYPE = STRIPS.as_arrow_array().type


def strip_rows(strips: np.ndarray) -> pa.Array:
    """Line strips (rows, per_row, points, 3) [m] as ``LineStrips3D:strips`` rows, built directly
    in Arrow (Rerun's converter loops over the strips in Python)."""
    rows, per_row, points, _ = strips.shape
    strip_t = STRIPS_TYPE.value_type
    xyz = pa.array(np.ascontiguousarray(strips, dtype=np.float32).reshape(-1))
    point = pa.FixedSizeListArray.from_arrays(xyz, type=strip_t.value_type)
    lines = pa.ListArray.from_arrays(
        pa.array(np.arange(0, rows * per_row * points + 1, points, dtype=np.int32)),
        point,
        type=strip_t,
    )
    offsets = pa.array(np.arange(0, rows * per_row + 1, per_row, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, lines, type=STRIPS_TYPE)


#: The component of a scalar series (its descriptor; the values are built directly in Arrow).
SCALARS = next(iter(rr.Scalars.columns(scalars=[0.0]))).descriptor


def scalar_rows(values: list[np.ndarray], rows: int) -> pa.Array:
    """``rows`` rows of ``Scalars:scalars``, each with one value of every series in ``values``."""
    k = len(values)
    flat = values[0] if k == 1 else np.column_stack(values).reshape(-1)
    offsets = pa.array(np.arange(0, rows * k + 1, k, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, pa.array(flat, pa.float64()))
