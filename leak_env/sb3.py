"""`LeakDetectionVecEnv`: Stable-Baselines3's VecEnv over the batched core (needs the sb3 extra).

SB3 cannot take a Gymnasium VectorEnv. This class speaks SB3's contract: ``reset()`` returns
observations only, ``step_wait()`` returns (obs, float32 rewards, bool dones, infos), a finished
env is reset at once and its last observation is in ``infos[i]["terminal_observation"]``.
Per env it behaves exactly as ``DummyVecEnv`` of `LeakDetectionEnv` s (tested). With the lean
info (the default) a step goes straight through the vector env's batch and the core: building
the vector env's batched info and unbatching it again cost more than the step itself at the
learners' 16 envs (182 against 91 us a step on 5x5, docs/performance.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from leak_env import core
from leak_env.evaluation import REPORT_REWARDS, report_adjustment
from leak_env.vector import LeakDetectionVectorEnv, check_actions


class LeakDetectionVecEnv(VecEnv):
    """``num_envs`` leak-detection episodes stepped in one batched call, for SB3 learners.

    Args:
        num_envs: number of envs (>= 1).
        **env_kwargs: the arguments of `LeakDetectionEnv` (`leak_env.env.ENV_ARGS`: rows, cols,
            scenario, representation, max_steps, p, rho, reward constants, nature, info).
            ``info`` defaults to ``"lean"`` here: SB3 and VecMonitor read only
            ``terminal_observation``, ``TimeLimit.truncated`` and, at an episode's end,
            ``outcome`` (the learners' books); ``info="full"`` gives `LeakDetectionEnv`'s infos.
        report_reward: ``"realised"`` (the env's reward) or ``"expected"``: a report's reward
            replaced by its expectation given every reading of the episode under Mother
            Nature's own model (`leak_env.evaluation.report_adjustment`, the per-episode term of
            the test rows' ``expected_return``), for learners (`baselines.sb3_configs`'s
            ``train_reward``). Every policy's expected return is unchanged, the reward's
            variance much smaller. Lean info only: the full step resets finished envs before
            their readings could be read.
    """

    def __init__(self, num_envs: int, report_reward: str = "realised", **env_kwargs: Any) -> None:
        env_kwargs = {"info": "lean", **env_kwargs}
        if report_reward not in REPORT_REWARDS:
            raise ValueError(f"report_reward must be one of {', '.join(REPORT_REWARDS)}; got {report_reward!r}")
        if report_reward == "expected" and env_kwargs["info"] != "lean":
            raise ValueError(f"report_reward 'expected' needs info 'lean'; got info {env_kwargs['info']!r}")
        self.report_reward = report_reward
        self.vector = LeakDetectionVectorEnv(num_envs=num_envs, autoreset_mode="SameStep", **env_kwargs)
        super().__init__(num_envs, self.vector.single_observation_space, self.vector.single_action_space)
        self._actions = np.zeros(num_envs, np.int64)

    def reset(self) -> np.ndarray:
        """Reset every env (with the seeds given to ``seed()``, once) and return observations."""
        seeds = [None if s is None else int(s) for s in self._seeds]
        obs, info = self.vector.reset(seed=seeds)
        self.reset_infos = _unbatch(info, self.num_envs, self.vector.cols)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions of the next `step_wait`."""
        actions = np.asarray(actions)
        if actions.size == self.num_envs:  # SB3 may hand (num_envs, 1)
            actions = actions.reshape(self.num_envs)
        self._actions = check_actions(actions, self.num_envs)  # floats are refused, not truncated

    def step_wait(self) -> VecEnvStepReturn:
        """Step every env; finished ones are reset in the same call."""
        if self.vector.info_mode == "lean":
            return self._step_lean()
        obs, rewards, terminated, truncated, info = self.vector.step(self._actions)
        dones = terminated | truncated
        infos = _unbatch(info, self.num_envs, self.vector.cols)
        if dones.any():
            final = _unbatch(info["final_info"], self.num_envs, self.vector.cols)
            for i in np.flatnonzero(dones):
                self.reset_infos[i] = infos[i]  # the info of the episode just started
                infos[i] = {**final[i], "terminal_observation": info["final_obs"][i]}
        for i in range(self.num_envs):
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), dones.astype(np.bool_), infos

    def _step_lean(self) -> VecEnvStepReturn:
        """The lean step on the vector env's batch, straight through the core (what SB3 reads only).

        The vector env's same-step autoreset without its batched info: the core's step, the
        observation, then for the envs that ended their end fields and last observation (what
        `_unbatch` of the vector env's lean info gives), their reset and their new observation.
        An episode ends only by an outcome (the deadline is the ``abort`` outcome), so
        ``TimeLimit.truncated`` is False.
        """
        vector, state = self.vector, self.vector.state
        if not vector._started.all():
            raise RuntimeError("call reset() before step()")
        rewards = core.step(vector.tables, state, self._actions)
        dones = state.outcome != 0
        obs = vector.representation.observe(state)
        infos: list[dict[str, Any]] = [{"TimeLimit.truncated": False} for _ in range(self.num_envs)]
        if dones.any():
            if self.report_reward == "expected":  # before the reset below clears the readings
                rewards[dones] += report_adjustment(vector.params, vector.tables, state, dones)
            cols = vector.cols
            for i in np.flatnonzero(dones).tolist():
                declared = int(state.declared[i])
                infos[i] = {
                    "outcome": core.OUTCOMES[state.outcome[i]],
                    "declared": None if declared < 0 else divmod(declared, cols),
                    "leak": divmod(int(state.leak[i]), cols),
                    "terminal_observation": obs[i].copy(),
                    "TimeLimit.truncated": False,
                }
                self.reset_infos[i] = {}
            core.reset(vector.tables, state, dones)
            vector.representation.observe_where(state, dones, obs)
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        """Nothing to release."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """An attribute of the underlying vector env, once per selected env."""
        return [getattr(self.vector, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Setting attributes per env is not supported by a batched env."""
        raise NotImplementedError("LeakDetectionVecEnv shares one model across envs; build a new one")

    def env_method(self, method_name: str, *args: Any, indices: VecEnvIndices = None, **kwargs: Any) -> list[Any]:
        """Call a method of the underlying vector env, once per selected env."""
        return [getattr(self.vector, method_name)(*args, **kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """No env is wrapped."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """The batched env does not render."""
        return [None] * self.num_envs


def _unbatch(info: dict[str, Any], num_envs: int, cols: int) -> list[dict[str, Any]]:
    """Gymnasium's batched info -> one dict per env, in `LeakDetectionEnv`'s format."""
    out: list[dict[str, Any]] = [{} for _ in range(num_envs)]
    for key, value in info.items():
        if key.startswith("_") or key in ("final_obs", "final_info"):
            continue
        mask = info[f"_{key}"]
        for i in np.flatnonzero(mask):
            if key == "reading_counts":
                out[i][key] = {s: a[i] for s, a in value.items() if not s.startswith("_")}
            elif key in ("position", "leak"):
                out[i][key] = (int(value[i][0]), int(value[i][1]))
            elif key == "declared":
                out[i][key] = None if value[i][0] < 0 else (int(value[i][0]), int(value[i][1]))
            elif key == "t":
                out[i][key] = int(value[i])
            else:
                out[i][key] = value[i]
    return out
