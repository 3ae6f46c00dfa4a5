"""The import path of the viewer code before it was split into modules, kept for its callers:
every public name of :mod:`upes_twin.viewer`."""

from typing import Any

import upes_twin.viewer as _viewer


def __getattr__(name: str) -> Any:
    return getattr(_viewer, name)
