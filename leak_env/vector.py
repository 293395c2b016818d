"""`LeakDetectionVectorEnv`: a native batched Gymnasium VectorEnv over `leak_env.core`."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from leak_env import core
from leak_env.actions import N_ACTIONS
from leak_env.env import batch_info, setup_env

_OUTCOMES = np.array([None, *core.OUTCOMES[1:]], dtype=object)
"""Outcome names by code for the batched info, None for a running env."""


def check_seeds(seed: int | list[int | None] | None, num_envs: int) -> list[int | None]:
    """Per-env seeds, Gymnasium's way: an int ``s`` seeds env ``i`` with ``s + i``."""
    if seed is None:
        return [None] * num_envs
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + i for i in range(num_envs)]
    seeds = list(seed)
    if len(seeds) != num_envs:
        raise ValueError(f"seed must be an int or a list of {num_envs} seeds; got {len(seeds)}")
    return seeds


def check_actions(actions: Any, num_envs: int) -> np.ndarray:
    """Return ``actions`` as int64 (num_envs,) in 0..5, else raise ValueError."""
    arr = np.asarray(actions)
    if arr.shape != (num_envs,) or not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"actions must be {num_envs} integers in 0..5; got shape {arr.shape}, dtype {arr.dtype}")
    if arr.size and (arr.min() < 0 or arr.max() >= N_ACTIONS):
        raise ValueError("actions must lie in 0..5 (N, S, E, W, sense, report)")
    return arr.astype(np.int64, copy=False)


class LeakDetectionVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` independent `LeakDetectionEnv` episodes stepped in one batched call.

    Env ``i`` reset with seed ``s + i`` follows exactly the episodes of a single env reset
    with seed ``s + i``. ``autoreset_mode`` is Gymnasium's: ``SAME_STEP`` (the default: a
    finished env is reset inside the step that ended it; its last observation and info are in
    ``info["final_obs"]`` and ``info["final_info"]``), ``NEXT_STEP`` (reset on the following
    step, which returns reward 0) or ``DISABLED`` (call ``reset(options={"reset_mask": m})``).
    Infos follow Gymnasium's vector convention: arrays with a leading env axis and a ``_key``
    mask; at an episode's end ``declared`` and ``leak`` are int (num_envs, 2) arrays of (y, x),
    with -1 where nothing was declared.
    Other arguments: see `LeakDetectionEnv`.
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        *,
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
        render_mode: str | None = None,
        **env_args: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1; got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("the vector env does not render; render a single LeakDetectionEnv")
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError as err:
            choices = ", ".join(m.value for m in AutoresetMode)
            raise ValueError(f"autoreset_mode {autoreset_mode!r} is unknown; choose one of {choices}") from err
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        setup = setup_env("LeakDetectionVectorEnv", env_args)
        self.rows, self.cols, self.params, self.tables, self.representation, self.info_mode = setup
        self.num_envs = int(num_envs)
        self.single_observation_space = self.representation.space
        self.single_action_space = gym.spaces.Discrete(N_ACTIONS)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.state = core.BatchState.empty(self.num_envs, self.rows, self.cols)
        self._started = np.zeros(self.num_envs, np.bool_)
        self._pending = np.zeros(self.num_envs, np.bool_)  # NEXT_STEP: reset on next step

    def _obs(self) -> np.ndarray:
        return self.representation.observe(self.state)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env, or those in ``options["reset_mask"]``; see `check_seeds`."""
        super().reset(seed=seed if isinstance(seed, (int, np.integer)) else None)
        mask = np.ones(self.num_envs, np.bool_)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], dtype=np.bool_)
            if mask.shape != (self.num_envs,):
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},)")
        for i, s in enumerate(check_seeds(seed, self.num_envs)):
            if not mask[i]:
                continue
            if s is not None:
                self.state.root_key[i] = core.root_key(s)
                self.state.episode[i] = 0
            elif not self._started[i]:
                self.state.root_key[i] = self.np_random.integers(0, 2**63, dtype=np.uint64)
        self._started |= mask
        self._pending &= ~mask
        core.reset(self.tables, self.state, mask)
        return self._obs(), self._info(np.zeros(self.num_envs, np.bool_))

    def _info(self, done: np.ndarray) -> dict[str, Any]:
        """Batched info of every env.

        Full info: `batch_info` of the current state, every key unmasked. Both modes:
        ``outcome`` (str), ``declared`` and ``leak`` ((y, x), -1 when none) are filled, and
        unmasked, only for the envs in ``done``.
        """
        out: dict[str, Any] = {}
        if self.info_mode == "full":
            for key, value in batch_info(self.tables, self.state).items():
                if key == "reading_counts":
                    value = {**value, **{f"_{s}": np.ones(self.num_envs, np.bool_) for s in value}}
                out[key], out[f"_{key}"] = value, np.ones(self.num_envs, np.bool_)
        if done.any():
            state = self.state
            outcome = _OUTCOMES[np.where(done, state.outcome, 0)]
            declared = np.empty((self.num_envs, 2), np.int64)
            np.divmod(state.declared, self.cols, out=(declared[:, 0], declared[:, 1]))
            declared[state.declared < 0] = -1
            leak = np.empty((self.num_envs, 2), np.int64)
            np.divmod(state.leak, self.cols, out=(leak[:, 0], leak[:, 1]))
            for key, value in (("outcome", outcome), ("declared", declared), ("leak", leak)):
                out[key], out[f"_{key}"] = value, done.copy()
        return out

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env; finished ones are reset according to ``autoreset_mode``."""
        actions = check_actions(actions, self.num_envs)
        if not self._started.all():
            raise RuntimeError("call reset() before step()")
        pending = self._pending.copy()
        if self.autoreset_mode == AutoresetMode.NEXT_STEP and pending.any():
            core.reset(self.tables, self.state, pending)
        elif self.autoreset_mode == AutoresetMode.DISABLED and (self.state.outcome != 0).any():
            raise RuntimeError("some envs have ended: reset them with options={'reset_mask': mask}")
        live = ~pending
        rewards = np.zeros(self.num_envs)
        if live.all():
            rewards = core.step(self.tables, self.state, actions)
        elif live.any():
            sub = self.state.take(live)
            rewards[live] = core.step(self.tables, sub, actions[live])
            self.state.put(live, sub)
        terminated = (self.state.outcome != 0) & live
        truncated = np.zeros(self.num_envs, np.bool_)
        obs = self._obs()
        if self.autoreset_mode == AutoresetMode.SAME_STEP and terminated.any():
            # The ended envs' last observations go to final_obs; only their rows of obs are
            # recomputed after the reset.
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(terminated):
                final_obs[i] = obs[i].copy()
            final_info = self._info(terminated)
            core.reset(self.tables, self.state, terminated)
            self.representation.observe_where(self.state, terminated, obs)
            info = self._info(np.zeros(self.num_envs, np.bool_))
            info["final_obs"], info["_final_obs"] = final_obs, terminated.copy()
            info["final_info"], info["_final_info"] = _mask_info(final_info, terminated), terminated.copy()
        else:
            info = self._info(terminated)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._pending = terminated
        return obs, rewards, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release: the batch lives in NumPy arrays."""


def _mask_info(info: dict[str, Any], mask: np.ndarray) -> dict[str, Any]:
    """Restrict a batched info to the envs in ``mask`` (Gymnasium's ``_key`` convention)."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        if key.startswith("_"):
            out[key] = value & mask
        elif isinstance(value, dict):
            out[key] = _mask_info(value, mask)
        else:
            out[key] = value
    return out
