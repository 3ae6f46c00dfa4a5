"""The controller interface and the registry that finds controller plugins by entry point.

A controller drives one joint. Each control sample (200 Hz on the device) it sees the measured
cable force [N] and the desired force with its first two derivatives, and returns the regulator
voltage [V]. Controllers live outside this package (``controllers/`` or any third-party package)
and register under the entry-point group ``upes_twin.controllers``::

    [project.entry-points."upes_twin.controllers"]
    my_ctrl = "my_pkg.my_module:MyController"

The class must satisfy :class:`Controller`. Its ``Params`` is a pydantic model whose fields are the
gains (unit and source in each field's description); ``DEFAULTS`` maps a joint kind ("shoulder",
"elbow") to the shipped gains for that kind.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache
from importlib.metadata import EntryPoint, entry_points
from typing import Any, ClassVar, Protocol, runtime_checkable

from pydantic import BaseModel, ValidationError

from upes_twin import plugins
from upes_twin.errors import ConfigError, format_validation_error

# The regulator input range [V] belongs to the VPPM model; controllers import it from here.
from upes_twin.plant.regulator import VOLTAGE_MAX_V as VOLTAGE_MAX_V
from upes_twin.plant.regulator import VOLTAGE_MIN_V as VOLTAGE_MIN_V

ENTRY_POINT_GROUP = "upes_twin.controllers"
_REQUIRED = ("Params", "DEFAULTS", "SIGNALS", "configure", "reset", "update", "signals")


@runtime_checkable
class Controller(Protocol):
    """One joint's force controller.

    Life cycle: ``configure(params, dt)`` once, ``reset()`` before each run, then
    ``update(t, y, xd, vd, ad)`` once per sample. ``signals()`` returns the internal signals
    named by ``SIGNALS`` (observer states, proxy, disturbance estimate, ...) after the latest
    update.
    """

    Params: ClassVar[type[BaseModel]]
    DEFAULTS: ClassVar[Mapping[str, Mapping[str, float]]]
    SIGNALS: ClassVar[tuple[str, ...]]

    def configure(self, params: BaseModel, dt: float) -> None:
        """Set gains from a validated ``Params`` and the sample time ``dt`` [s]."""

    def reset(self) -> None:
        """Forget all internal state; the next update behaves as the first after configure."""

    def update(self, t: float, y: float, xd: float, vd: float, ad: float) -> float:
        """Regulator voltage [V] in [0, 10] from time t [s], measured force y [N],
        desired force xd [N], its rate vd [N/s] and its second derivative ad [N/s^2]."""

    def signals(self) -> tuple[float, ...]:
        """Internal signals after the latest update, in the order of ``SIGNALS``."""


@cache
def _entry_points() -> dict[str, EntryPoint]:
    return plugins.unique(entry_points(group=ENTRY_POINT_GROUP), "controller")


def available() -> list[str]:
    """Names of every installed controller, sorted."""
    return sorted(_entry_points())


def controller_class(name: str) -> type[Controller]:
    """The class registered as ``name``; ConfigError naming the installed ones if unknown."""
    return plugins.load(_entry_points(), name, "controller", _REQUIRED)


def controller_params(
    name: str, kind: str, overrides: Mapping[str, Any] | None = None, source: str = ""
) -> BaseModel:
    """Validated gains of controller ``name`` for a joint kind: defaults, then ``overrides``."""
    cls = controller_class(name)
    if kind not in cls.DEFAULTS:
        raise ConfigError(
            f"controller {name!r} has no defaults for joint kind {kind!r}; "
            f"allowed: {', '.join(cls.DEFAULTS)}"
        )
    values = {**cls.DEFAULTS[kind], **(overrides or {})}
    try:
        return cls.Params(**values)
    except ValidationError as err:
        where = f"{source}: " if source else ""
        raise ConfigError(f"{where}controller {name!r}: " + format_validation_error(err)) from None


def create(
    name: str, kind: str, dt: float, overrides: Mapping[str, Any] | None = None, source: str = ""
) -> Controller:
    """A configured, reset controller instance for one joint of the given kind."""
    params = controller_params(name, kind, overrides, source)
    ctrl = controller_class(name)()
    ctrl.configure(params, dt)
    ctrl.reset()
    return ctrl


def describe(name: str) -> str:
    """Parameters of a controller with units and per-kind defaults, plus its own description."""
    cls = controller_class(name)
    lines = [f"{name}: {(cls.__doc__ or '').strip().splitlines()[0] if cls.__doc__ else ''}"]
    for field, info in cls.Params.model_fields.items():
        defaults = ", ".join(f"{k}={v.get(field)}" for k, v in cls.DEFAULTS.items())
        lines.append(f"  {field:<10} {info.description or ''} [defaults: {defaults}]")
    extra = getattr(cls, "describe", None)
    if callable(extra):
        for kind in cls.DEFAULTS:
            lines.append(f"  {kind}: {extra(controller_params(name, kind))}")
    return "\n".join(lines)
