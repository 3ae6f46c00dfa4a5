"""Compiled per-sample arithmetic: numba's ``njit`` with the options every kernel shares.

The twin's per-sample path works on four joints; in Python each operation costs more than the
arithmetic it does. The drive-train components (regulator, pressure hysteresis, PMA law, area
drift, sensors) write their per-joint arithmetic once as compiled functions, which their own array
methods and the twin's fused per-sample kernel (:mod:`upes_twin.plant.drivetrain`) both call. The 3D
scene's cable arcs (:mod:`upes_twin.viewer.scene3d`) use the same decorator.
``cache=True`` keeps the machine code on disk (``__pycache__``), so only the first run compiles.

numba is imported, and the kernels handed to it, at the first call of any kernel (when a
simulation is built), not when the modules are imported: the commands that only read files
(``upes-twin list``, ``params``, ``--help``) do not pay numba's import and cache (0.3 s).

A process that runs one short simulation calls :func:`interpret` first: every kernel is then its
own Python function and numba is not imported (its import, its typing registries and its cache
cost about 0.8 s before the first sample, more than a short run's samples cost in Python). The
Python forms do the same operations in the same order on float64 scalars, so a run gives the
same numbers bit for bit either way (``tests/test_interpret.py``; a kernel squares by
multiplying, since NumPy's scalar ``x ** 2`` calls ``pow``, which can differ from numba's
``x * x`` in the last bit). The loop keeps to its per-sample path meanwhile; :func:`dispatcher`
compiles every kernel, the names go over to numba's dispatchers, and compiled spans run again.
"""

from __future__ import annotations

import functools
import inspect
import sys
from collections.abc import Callable
from typing import Any

#: numba.njit with the shared options, once numba is imported: cached, NumPy's error model (a
#: division by zero gives inf or NaN, as in NumPy, instead of raising inside compiled code).
_njit: Callable[[Callable[..., Any]], Any] | None = None
#: Every kernel made before numba was imported, and each by its Python function.
_kernels: list[_Deferred] = []
_by_function: dict[int, _Deferred] = {}  # by id(py_func): each lives as long as its kernel
_interpreted = False


class _Deferred:
    """A kernel before numba is imported: its first call compiles every kernel, then runs (while
    the kernels are interpreted, it calls its Python function)."""

    def __init__(self, fn: Callable[..., Any], signature: str | None = None) -> None:
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self.signature = signature
        self.dispatcher: Any = fn if _interpreted else None

    def __call__(self, *args: Any) -> Any:
        if self.dispatcher is None:
            _compile_all()
        return self.dispatcher(*args)


def kernel(fn: Callable[..., Any] | None = None, *, signature: str | None = None) -> Any:
    """Decorator of a compiled per-sample function (numba ``njit``, deferred until first use).

    ``signature`` (numba's string form) compiles it for exactly those types, as is needed for a
    kernel that is passed to another as a first-class function (its callers are then cached by
    the function's type, not by its identity); ``@kernel(signature=...)``.
    """
    if fn is None:
        return functools.partial(kernel, signature=signature)
    if _njit is not None:
        return _compile(fn, signature)
    placeholder = _Deferred(fn, signature)
    _kernels.append(placeholder)
    _by_function[id(fn)] = placeholder
    return placeholder


def interpret() -> None:
    """Run every kernel as its own Python function until something needs machine code (see the
    module docstring); nothing once numba has compiled them."""
    global _interpreted
    if _njit is None and not _interpreted:
        _interpreted = True
        for placeholder in _kernels:
            placeholder.dispatcher = placeholder.py_func
        _rebind()


def interpreting() -> bool:
    """True while the kernels run as Python (:func:`interpret`)."""
    return _interpreted


def argument_index(fn: Any, name: str) -> int:
    """Position of the argument ``name`` of kernel ``fn`` (for code that reads one element of
    the kernel's argument tuple: named here, so an argument added before it cannot shift it)."""
    return list(inspect.signature(getattr(fn, "py_func", fn)).parameters).index(name)


def dispatcher(fn: Any) -> Any:
    """The numba dispatcher of a kernel, given as itself or as its Python function (compiling
    every kernel first if need be)."""
    placeholder = fn if isinstance(fn, _Deferred) else _by_function.get(id(fn))
    if placeholder is None:
        return fn
    if _njit is None:
        _compile_all()
    return placeholder.dispatcher


def _compile(fn: Callable[..., Any], signature: str | None) -> Any:
    assert _njit is not None
    if signature is None:
        return _njit(fn)
    from numba import njit

    return njit(signature, cache=True, error_model="numpy")(fn)


def _compile_all() -> None:
    """Give every kernel its numba dispatcher, and put the dispatcher in its place in the
    project's modules (:func:`_rebind`). Kernels with a signature compile (or load from the
    cache) at once, so they come last, when their callees' names already hold dispatchers."""
    global _njit, _interpreted
    from upes_twin import interrupts

    with interrupts.blocked():  # a Ctrl-C meanwhile would leave numba half-imported: it waits
        from numba import njit
        from numba.core.registry import cpu_target

        # numba imports its lowering registries at the first compile or cache load: now, while
        # a signal waits, not later in the middle of a kernel's first call.
        cpu_target.target_context.refresh()

    _njit = njit(cache=True, error_model="numpy")
    _interpreted = False
    for signed in (False, True):
        for placeholder in _kernels:
            if (placeholder.signature is not None) == signed:
                placeholder.dispatcher = _compile(placeholder.py_func, placeholder.signature)
        _rebind()


def _rebind() -> None:
    """Put each kernel's current form (its dispatcher or its Python function) in place of the
    kernel in the project's modules: numba finds a kernel's callees among its module's globals,
    and the per-sample callers then call it with no Python wrapper between."""
    namespaces = {id(p.py_func.__globals__): p.py_func.__globals__ for p in _kernels}
    for name, module in list(sys.modules.items()):
        if name.startswith("upes_twin"):
            namespaces[id(vars(module))] = vars(module)
    for names in namespaces.values():
        for key, value in list(names.items()):
            found = value if isinstance(value, _Deferred) else _by_function.get(id(value))
            if found is not None and found.dispatcher is not None:
                names[key] = found.dispatcher
