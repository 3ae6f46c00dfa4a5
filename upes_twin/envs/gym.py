"""The Gymnasium environment ``upes_twin/ForceTracking-v0`` on :class:`TrackingCore`.

Observation: a flat ``Box`` of float32, the rows of :data:`~upes_twin.envs.core.FIELDS` one after
the other (n driven joints each): measured force [N], desired force [N], rate [N/s],
acceleration [N/s^2], encoder angle [rad], previous action [V]. Each call returns a new array
(a copy of the core's buffer: a caller may keep it, e.g. in a replay buffer).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from upes_twin.envs.core import FIELDS, TrackingCore


class ForceTrackingEnv(gymnasium.Env):
    """Cable-force tracking on the UPES twin; keyword arguments as :class:`TrackingCore`."""

    metadata = {"render_modes": []}

    def __init__(self, scenario: str = "noload_elbow_260", **options: Any) -> None:
        self.core = core = TrackingCore(scenario, **options)
        n = core.n
        self.action_space = spaces.Box(core.action_low, core.action_high, (n,), np.float32)
        force_lo, force_hi = core.twin.load_cell.range_n
        low = np.full((len(FIELDS), n), -np.inf, dtype=np.float32)
        high = np.full((len(FIELDS), n), np.inf, dtype=np.float32)
        low[0], high[0] = force_lo, force_hi
        low[5], high[5] = core.action_low, core.action_high
        self.observation_space = spaces.Box(low.ravel(), high.ravel(), dtype=np.float32)
        self._flat = core.obs.reshape(-1)  # a view of the core's buffer

    def _info(self) -> dict[str, Any]:
        # Empty unless asked: every key costs a vector env an array update per step.
        if self.core.true_force_info:
            return {"cable_tension_N": self.core.true_force()}
        return {}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (``seed``: see :meth:`TrackingCore.reset`); ``options`` unused."""
        super().reset(seed=seed)
        self.core.reset(seed)
        info = self._info()
        info["seed"] = self.core.episode_seed
        if self.core.drawn:
            info["randomized"] = dict(self.core.drawn)
        return self._flat.copy(), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control sample (5 ms) with the action held."""
        reward, terminated, truncated = self.core.step(action)
        return self._flat.copy(), reward, terminated, truncated, self._info()
