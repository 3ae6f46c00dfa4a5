"""Errors the user can act on: each names the field or item and what is allowed."""

from __future__ import annotations

from pydantic import ValidationError


class ConfigError(ValueError):
    """Bad user input: a parameter or scenario file, a name, a value. One line, no traceback."""


def format_validation_error(err: ValidationError, source: str = "") -> str:
    """One line naming the file, the first offending field and what is allowed."""
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"]) or "(root)"
    msg = first["msg"]
    if first["type"] == "extra_forbidden":
        msg = "unknown field"
    got = first.get("input")
    got_txt = "" if first["type"] in ("missing", "extra_forbidden") else f" (got {got!r})"
    more = len(err.errors()) - 1
    tail = f"; and {more} more error(s)" if more else ""
    prefix = f"{source}: " if source else ""
    return f"{prefix}{loc}: {msg}{got_txt}{tail}"
