"""Entry-point plugins: the shared lookup behind the controller and intent-source registries."""

from __future__ import annotations

from collections.abc import Iterable
from importlib.metadata import EntryPoint
from typing import Any

from upes_twin.errors import ConfigError


def unique(found: Iterable[EntryPoint], what: str) -> dict[str, EntryPoint]:
    """Entry points by name; ConfigError if one name points at two different objects."""
    out: dict[str, EntryPoint] = {}
    for ep in found:
        if ep.name in out and out[ep.name].value != ep.value:
            raise ConfigError(
                f"{what} {ep.name!r} is registered twice: {out[ep.name].value} and {ep.value}"
            )
        out[ep.name] = ep
    return out


def load(eps: dict[str, EntryPoint], name: str, what: str, required: Iterable[str]) -> Any:
    """The object registered as ``name``, checked for the ``required`` attributes.

    ConfigError naming the installed plugins if ``name`` is unknown, or the missing attributes.
    """
    if name not in eps:
        raise ConfigError(f"unknown {what} {name!r}; installed: {', '.join(sorted(eps))}")
    obj = eps[name].load()
    missing = [a for a in required if not hasattr(obj, a)]
    if missing:
        raise ConfigError(f"{what} {name!r} ({eps[name].value}) lacks {', '.join(missing)}")
    return obj
