"""Output files that are never left half-written: written next to their path, then moved there."""

from __future__ import annotations

import os
from pathlib import Path


def move_into_place(tmp: Path, path: Path) -> None:
    """Rename the finished file ``tmp`` to ``path``. An old file at ``path`` is renamed aside
    first (to ``tmp`` + ``.old``) and removed last: if the process dies in between it is still
    there, and if the move fails it is put back.

    Not ``os.replace``: ext4 writes a file renamed over another out to disk at once
    (``auto_da_alloc``), 3 ms for a 4 MB recording. Nothing here waits for the disk (no fsync):
    the kernel writes the file out in its own time.
    """
    if not path.is_file():  # nothing to keep (or a directory: os.replace says why it fails)
        os.replace(tmp, path)
        return
    old = tmp.with_name(tmp.name + ".old")
    path.rename(old)
    try:
        tmp.rename(path)
    except BaseException:
        old.rename(path)
        raise
    old.unlink()


def atomic_write(path: Path, text: str) -> None:
    """Write a text file via a temporary sibling (:func:`move_into_place`): an existing file is
    never half-written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    move_into_place(tmp, path)
