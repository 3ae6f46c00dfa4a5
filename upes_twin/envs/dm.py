"""The dm_env environment on :class:`TrackingCore`: the same observations, reward and seeds as
the Gymnasium one, observations as an OrderedDict of named float32 arrays (n driven joints each).

A terminated episode ends with discount 0, a truncated one (the scenario's duration) with
discount 1. ``step`` on a fresh environment or after LAST starts a new episode (FIRST) and ignores
the action, as dm_env requires. Each observation is a new array (one copy of the core's buffer,
the dict's entries are its rows).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import dm_env
import numpy as np
from dm_env import specs

from upes_twin.envs.core import FIELDS, make_core


class ForceTrackingDmEnv(dm_env.Environment):
    """Cable-force tracking on the UPES twin; keyword arguments as :class:`TrackingCore`."""

    def __init__(self, scenario: str = "noload_elbow_260", **options: Any) -> None:
        self.core = make_core(scenario, options)
        self._need_reset = True

    def _observation(self) -> OrderedDict[str, np.ndarray]:
        return OrderedDict(zip(FIELDS, self.core.obs.copy(), strict=True))

    def reset(self) -> dm_env.TimeStep:
        """Start an episode with the next seed (the constructor's, then its stream)."""
        self.core.reset()
        self._need_reset = False
        return dm_env.restart(self._observation())

    def step(self, action: np.ndarray) -> dm_env.TimeStep:
        """One control sample (5 ms) with the action held."""
        if self._need_reset:
            return self.reset()
        reward, terminated, truncated = self.core.step(action)
        if terminated:
            self._need_reset = True
            return dm_env.termination(reward, self._observation())
        if truncated:
            self._need_reset = True
            return dm_env.truncation(reward, self._observation())
        return dm_env.transition(reward, self._observation())

    def action_spec(self) -> specs.BoundedArray:
        """Regulator voltages (or residuals) [V] of the driven joints."""
        c = self.core
        name = "residual_V" if c.residual_of else "voltage_V"
        return specs.BoundedArray((c.n,), np.float32, c.action_low, c.action_high, name)

    def observation_spec(self) -> OrderedDict[str, specs.Array]:
        """One (n,) float32 array per field of :data:`~upes_twin.envs.core.FIELDS`."""
        return OrderedDict((f, specs.Array((self.core.n,), np.float32, f)) for f in FIELDS)
