"""Compiled per-sample arithmetic: numba's ``njit`` with the options every kernel shares.

The twin's per-sample path works on four joints; in Python each operation costs more than the
arithmetic it does. The drive-train components (regulator, pressure hysteresis, PMA law, area
drift, sensors) write their per-joint arithmetic once as compiled functions, which their own array
methods and the twin's fused per-sample kernel (:mod:`upes_twin.plant.drivetrain`) both call. The 3D
scene's cable arcs (:mod:`upes_twin.viewer.scene3d`) use the same decorator.
``cache=True`` keeps the machine code on disk (``__pycache__``), so only the first run compiles.
"""

from __future__ import annotations

from numba import njit

#: Decorator for the compiled per-joint functions: cached, NumPy's error model (a division by zero
#: gives inf or NaN, as in NumPy, instead of raising inside compiled code).
kernel = njit(cache=True, error_model="numpy")
