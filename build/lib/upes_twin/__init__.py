"""upes-twin: a MuJoCo digital twin of the UPES of Chu et al., Actuators 2022, 11, 231.

The public API, imported on first use::

    from upes_twin import Twin, TwinParams, load_params
    twin = Twin(load_params("my_params.toml"), seed=1)
    twin.step([3.0, 0.0, 0.0, 0.0])          # regulator voltages [V], JOINTS order
    twin.cable_tension("left_shoulder")      # [N]

    from upes_twin import load_scenario, run
    result = run(*load_scenario("noload_shoulder_260"))
    result.metrics                           # max |e| and RMSE [N] per driven joint
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_EXPORTS = {
    "Twin": "upes_twin.plant.twin",
    "OBSERVATION": "upes_twin.plant.twin",
    "TwinParams": "upes_twin.params",
    "load_params": "upes_twin.params",
    "with_overrides": "upes_twin.params",
    "JOINTS": "upes_twin.joints",
    "ConfigError": "upes_twin.errors",
    "Scenario": "upes_twin.sim.scenario",
    "load_scenario": "upes_twin.sim.scenario",
    "RunResult": "upes_twin.sim.simulation",
    "run": "upes_twin.sim.simulation",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'upes_twin' has no attribute {name!r}")
