"""What every command shares: output files written whole, and checked before any work starts."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from upes_twin.errors import ConfigError
from upes_twin.files import atomic_write


def json_out(path: str | None, data: Any) -> None:
    """Write ``data`` as JSON to ``path`` (whole, through a temporary file) and say so."""
    if path:
        atomic_write(Path(path), json.dumps(data, indent=2) + "\n")
        print(f"wrote {path}")


def check_writable(*paths: str | None) -> None:
    """Fail before any run if an output path cannot be written (a directory, no parent...)."""
    for p in paths:
        if not p:
            continue
        path = Path(p)
        if path.is_dir():
            raise ConfigError(f"{p}: is a directory, expected a file path")
        parent = path.parent if str(path.parent) else Path(".")
        if parent.exists() and not os.access(parent, os.W_OK):
            raise ConfigError(f"{p}: directory {parent} is not writable")


def safe_name(name: str) -> str:
    """``name`` with every character a file name should not hold replaced by ``_``."""
    return "".join(c if c.isalnum() or c in "-_.=" else "_" for c in name)
