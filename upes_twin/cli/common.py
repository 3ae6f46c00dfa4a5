"""What every command shares: output files written whole, and checked before any work starts."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from upes_twin.errors import ConfigError
from upes_twin.files import atomic_write


def json_out(path: str | None, data: Any) -> None:
    """Write ``data`` as JSON to ``path`` (whole, through a temporary file) and say so."""
    if path:
        atomic_write(Path(path), json.dumps(data, indent=2) + "\n")
        print(f"wrote {path}")


def check_writable(*paths: str | Path | None, directory: bool = False) -> None:
    """Fail before any work starts if an output path cannot be written.

    Each path is a file to be written (or, with ``directory=True``, a folder to write into). Its
    missing parent folders are created, and a probe file is written and removed in the folder
    that will hold it, so a parent that is a file, a read-only filesystem or a folder that cannot
    be created is reported now, as one ConfigError naming the path and the reason, not after
    minutes of simulation.
    """
    for p in paths:
        if not p:
            continue
        path = Path(p)
        if directory:
            if path.exists() and not path.is_dir():
                raise ConfigError(f"{p}: exists and is not a directory")
            folder = path
        else:
            if path.is_dir():
                raise ConfigError(f"{p}: is a directory, expected a file path")
            folder = path.parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
            fd, probe = tempfile.mkstemp(prefix=".upes-twin-probe-", dir=folder)
            os.close(fd)
            os.unlink(probe)
        except OSError as err:
            reason = err.strerror or str(err)
            if isinstance(err, (FileExistsError, NotADirectoryError)):
                reason = "a parent is a file, not a directory"
            raise ConfigError(f"{p}: cannot write there ({reason})") from None


def safe_name(name: str) -> str:
    """``name`` with every character a file name should not hold replaced by ``_``."""
    return "".join(c if c.isalnum() or c in "-_.=" else "_" for c in name)
