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
from gymnasium.vector.utils import batch_space

from upes_twin.envs.core import FIELDS, make_core
from upes_twin.errors import ConfigError


class ForceTrackingEnv(gymnasium.Env):
    """Cable-force tracking on the UPES twin; keyword arguments as :class:`TrackingCore`."""

    metadata = {"render_modes": []}

    def __init__(self, scenario: str = "noload_elbow_260", **options: Any) -> None:
        self.core = core = make_core(scenario, options)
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


class ForceTrackingVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` episodes stepped one after the other in this process, without a wrapper per
    sub-environment: ``gymnasium.make_vec(id, num_envs)`` builds it (mode "vector_entry_point",
    the default for this id). Same observations, rewards and seeds as :class:`ForceTrackingEnv`
    under ``SyncVectorEnv`` (next-step autoreset: the step after an episode's end resets that
    sub-environment, with reward 0); keyword arguments as :class:`TrackingCore`.
    """

    metadata = {"render_modes": [], "autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP}

    def __init__(
        self, num_envs: int = 1, scenario: str = "noload_elbow_260", **options: Any
    ) -> None:
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ConfigError(f"num_envs: expected a whole number >= 1, got {num_envs!r}")
        one = ForceTrackingEnv(scenario, **options)
        self.cores = [one.core] + [make_core(scenario, options) for _ in range(num_envs - 1)]
        self.num_envs = num_envs
        self.single_action_space = one.action_space
        self.single_observation_space = one.observation_space
        self.action_space = batch_space(one.action_space, num_envs)
        self.observation_space = batch_space(one.observation_space, num_envs)
        self._obs = np.zeros(self.observation_space.shape, np.float32)
        self._rewards = np.zeros(num_envs)
        self._terminated = np.zeros(num_envs, bool)
        self._truncated = np.zeros(num_envs, bool)
        self._autoreset = np.zeros(num_envs, bool)
        self._flats = [c.obs.reshape(-1) for c in self.cores]

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start every episode; an int seed gives sub-environment i the seed + i (as
        SyncVectorEnv), a list one seed each."""
        super().reset(seed=seed if isinstance(seed, int) else None)
        seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else seed
        seeds = seeds if seeds is not None else [None] * self.num_envs
        if len(seeds) != self.num_envs:
            raise ConfigError(f"seed: expected {self.num_envs} seeds, got {len(seeds)}")
        for i, (core, s) in enumerate(zip(self.cores, seeds, strict=True)):
            core.reset(s)
            self._obs[i] = self._flats[i]
        self._autoreset[:] = False
        return self._obs.copy(), {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One control sample (5 ms) of every sub-environment, actions (num_envs, n)."""
        rewards, terminated, truncated = self._rewards, self._terminated, self._truncated
        for i, core in enumerate(self.cores):
            if self._autoreset[i]:
                core.reset()
                rewards[i], terminated[i], truncated[i] = 0.0, False, False
            else:
                rewards[i], terminated[i], truncated[i] = core.step(actions[i])
            self._obs[i] = self._flats[i]
        np.logical_or(terminated, truncated, out=self._autoreset)
        return self._obs.copy(), rewards.copy(), terminated.copy(), truncated.copy(), {}
