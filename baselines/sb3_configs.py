"""Frozen configs of the Stable-Baselines3 learners: DQN, QR-DQN, PPO and RecurrentPPO.

Every field that SB3 (or sb3-contrib) takes carries SB3's own argument name and goes to the
algorithm's constructor unchanged (`sb3_kwargs`); ``net_arch`` and the few architecture
fields go into ``policy_kwargs`` (`policy_kwargs`). The remaining fields belong to this
package and say how the env is presented to the learner while it learns (`ENV_FIELDS`):
``n_envs``, ``reward_scale``, ``train_max_steps``, ``time_feature``, ``train_reward``; and DQN's
``double_q``.
Test episodes always run the caller's env (thesis: ``max_steps=1000``) with rewards unscaled.

Defaults are chosen for this env (SPEC.md section 9), not SB3's; what mattered, measured on
3x3 ``prob`` with corr_corr (greedy test episodes, max_steps 1000):

- ``gamma = 1``: at 0.99 never reporting is the exact optimum of the discounted objective for
  any policy that does not see the step count, and greedy test episodes abort.
- ``reward_scale = 1/1000`` (a fixed scale, not ``VecNormalize``'s running one: the
  objective stays put and runs stay reproducible): rewards of 0 / -1000 / -2000 otherwise
  give value losses of order 1e6.
- ``time_feature`` with ``train_max_steps = 30``: the learning episodes abort after 30 actions
  and the learner sees ``1 - t/30``; test episodes keep 1000 steps and the feature stays 0
  after step 30. Without it the greedy DQN and PPO policies never report (every test
  episode aborts, -3000) or report erratically: no belief representation tells a
  memoryless greedy policy that waiting has stopped paying. Waiting ~10 steps then reporting
  already gets most of the attainable return, so a 30-step deadline costs little.
- DQN / QR-DQN ``n_steps = 10``: with gamma = 1 and 1-step targets the "keep going" values
  bootstrap on their own max in a loop of near-identical beliefs and drift above 0 (measured
  +0.08 where every true value is below -0.4); 10-step targets keep them in range. Double
  Q-learning (``double_q``) is on; it alone did not stop the drift.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, ClassVar

from leak_env.evaluation import REPORT_REWARDS

ENV_FIELDS = ("n_envs", "reward_scale", "train_max_steps", "time_feature", "train_reward")
"""Fields of every config that shape the learning env, not the SB3 algorithm."""

TRAIN_REWARDS = REPORT_REWARDS
"""What ``train_reward`` may be: the env's reward, or a report's expectation given the readings."""


class _Config:
    """Shared methods of the configs (no fields: each config lists all of its own)."""

    algo: ClassVar[str]
    _policy_fields: ClassVar[tuple[str, ...]] = ("net_arch",)
    _own_fields: ClassVar[tuple[str, ...]] = ENV_FIELDS

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if isinstance(value, list):  # JSON gives lists; keep the dataclass hashable
                object.__setattr__(self, f.name, tuple(value))
        if not isinstance(self.n_envs, int) or self.n_envs < 1:
            raise ValueError(f"n_envs must be an integer >= 1; got {self.n_envs!r}")
        if not isinstance(self.train_max_steps, int) or self.train_max_steps < 1:
            raise ValueError(f"train_max_steps must be an integer >= 1; got {self.train_max_steps!r}")
        if not (isinstance(self.reward_scale, (int, float)) and math.isfinite(self.reward_scale)
                and self.reward_scale > 0):
            raise ValueError(f"reward_scale must be a positive number; got {self.reward_scale!r}")
        if self.train_reward not in TRAIN_REWARDS:
            raise ValueError(f"train_reward must be one of {', '.join(TRAIN_REWARDS)}; got {self.train_reward!r}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1]; got {self.gamma!r}")
        if any(not isinstance(h, int) or h < 1 for h in self.net_arch):
            raise ValueError(f"net_arch must be a sequence of positive layer sizes; got {self.net_arch!r}")

    def sb3_kwargs(self) -> dict[str, Any]:
        """The SB3 constructor arguments of this config (without ``policy_kwargs``)."""
        skip = set(self._policy_fields) | set(self._own_fields)
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in skip}  # type: ignore[arg-type]

    def policy_kwargs(self) -> dict[str, Any]:
        """The ``policy_kwargs`` of the SB3 constructor."""
        out = {name: getattr(self, name) for name in self._policy_fields}
        out["net_arch"] = list(self.net_arch)
        return out

    def to_dict(self) -> dict[str, Any]:
        """The config as a JSON-ready dict, with its ``algo``."""
        data = asdict(self)  # type: ignore[call-overload]
        return {"algo": self.algo, **{k: list(v) if isinstance(v, tuple) else v for k, v in data.items()}}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Any:
        """Inverse of `to_dict`; unknown keys, or another algorithm's ``algo``, are an error."""
        data = dict(data)
        algo = data.pop("algo", cls.algo)
        if algo != cls.algo:
            raise ValueError(f"{cls.__name__} is for algo {cls.algo!r}; got {algo!r}")
        names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"{cls.__name__} has no field(s) {unknown}; fields: {sorted(names)}")
        return cls(**data)


@dataclass(frozen=True)
class DQNConfig(_Config):
    """Stable-Baselines3 DQN, with double Q-learning by default (see the module docstring)."""

    algo: ClassVar[str] = "dqn"
    learning_rate: float = 5e-4
    """Adam step size; constant."""
    buffer_size: int = 50_000
    """Replay capacity: a few hundred thousand steps at most per run, so 50k keeps recent data."""
    learning_starts: int = 1_000
    """Random-policy steps before the first update."""
    batch_size: int = 64
    """Replay minibatch size."""
    tau: float = 1.0
    """Target update coefficient (1: hard copy every ``target_update_interval`` steps)."""
    gamma: float = 1.0
    """Discount; 1 so that the objective is the test return (SPEC.md section 9)."""
    train_freq: int = 4
    """Env steps (per env) between updates."""
    gradient_steps: int = 1
    """Gradient steps per update."""
    n_steps: int = 10
    """n-step returns (SB3's NStepReplayBuffer). With gamma = 1 and 1-step targets the "keep
    going" values feed on their own max and drift above 0 (a loop of near-identical beliefs);
    10 real rewards per target damp that tenfold. Good episodes last ~10-20 steps."""
    target_update_interval: int = 1_000
    """Env steps between target-network copies; SB3's 10k is too slow for runs of ~100k steps."""
    exploration_fraction: float = 0.3
    """Fraction of the run over which epsilon falls to its final value."""
    exploration_initial_eps: float = 1.0
    """Initial epsilon."""
    exploration_final_eps: float = 0.05
    """Final epsilon (the thesis's 0.05)."""
    max_grad_norm: float = 10.0
    """Gradient-norm clip."""
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layers of the Q network (``policy_kwargs``)."""
    double_q: bool = True
    """Double Q-learning (van Hasselt 2016): the online net picks the next action, the target net
    values it. The max over six near-equal noisy values otherwise overrates "keep going"."""
    n_envs: int = 1
    """Learning envs stepped together (``LeakDetectionVecEnv``)."""
    reward_scale: float = 1e-3
    """Learning rewards are multiplied by this (0 / -1000 -> 0 / -1)."""
    train_max_steps: int = 30
    """``max_steps`` of learning episodes (the test episodes keep the caller's, 1000): with the
    time feature, a deadline 30 steps away makes "report" the best action near it."""
    time_feature: bool = True
    """Append ``1 - t / train_max_steps`` (clipped at 0) to the observation (sb3-contrib's
    TimeFeatureWrapper, at VecEnv level; test episodes get it from `EpisodeAdapter`). Without
    it no belief representation tells the greedy policy that waiting has stopped paying, and
    its test episodes abort; with it they end by t ~ ``train_max_steps`` at the latest."""
    train_reward: str = "realised"
    """``"realised"``: the env's own reward. ``"expected"``: a report's reward replaced by its
    expectation given every reading of the episode under Mother Nature's own model
    (``-1000 * (1 - P(L = declared | readings))``, `leak_env.evaluation.report_adjustment`), the
    per-step reward the test rows' ``expected_return`` adds up. By the tower property every
    policy's expected return is the same under both, so the optimum does not move; the reward's
    variance is far smaller (a report's reward is then no longer 0 or -1000 by chance). Moves,
    senses and aborts keep their rewards. Learning only (test episodes score the env's reward)
    and on the batched env only (`make_learning_env`); a warm start's value fit
    (`baselines.imitation`) keeps the teacher's realised returns, of the same expectation."""

    _own_fields: ClassVar[tuple[str, ...]] = (*ENV_FIELDS, "double_q")


@dataclass(frozen=True)
class QRDQNConfig(_Config):
    """sb3-contrib QR-DQN: distributional value targets, otherwise as `DQNConfig`."""

    algo: ClassVar[str] = "qrdqn"
    learning_rate: float = 5e-4
    """Adam step size; constant."""
    buffer_size: int = 50_000
    """Replay capacity."""
    learning_starts: int = 1_000
    """Random-policy steps before the first update."""
    batch_size: int = 64
    """Replay minibatch size."""
    tau: float = 1.0
    """Target update coefficient."""
    gamma: float = 1.0
    """Discount; 1 (SPEC.md section 9)."""
    train_freq: int = 4
    """Env steps (per env) between updates."""
    gradient_steps: int = 1
    """Gradient steps per update."""
    n_steps: int = 10
    """n-step returns (see `DQNConfig.n_steps`)."""
    target_update_interval: int = 1_000
    """Env steps between target-network copies."""
    exploration_fraction: float = 0.3
    """Fraction of the run over which epsilon falls."""
    exploration_initial_eps: float = 1.0
    """Initial epsilon."""
    exploration_final_eps: float = 0.05
    """Final epsilon."""
    max_grad_norm: float = 10.0
    """Gradient-norm clip (sb3-contrib's default is none)."""
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layers of the quantile network (``policy_kwargs``)."""
    n_quantiles: int = 25
    """Quantiles per action (``policy_kwargs``); the 0 / -1 report outcome is bimodal."""
    n_envs: int = 1
    """Learning envs stepped together."""
    reward_scale: float = 1e-3
    """Learning rewards are multiplied by this."""
    train_max_steps: int = 30
    """``max_steps`` of learning episodes (see `DQNConfig.train_max_steps`)."""
    time_feature: bool = True
    """Append the time feature (see `DQNConfig.time_feature`)."""
    train_reward: str = "realised"
    """The reward it learns from: ``"realised"`` or ``"expected"`` (see `DQNConfig.train_reward`)."""

    _policy_fields: ClassVar[tuple[str, ...]] = ("net_arch", "n_quantiles")


@dataclass(frozen=True)
class PPOConfig(_Config):
    """Stable-Baselines3 PPO over ``n_envs`` batched envs (see the module docstring)."""

    algo: ClassVar[str] = "ppo"
    learning_rate: float = 3e-4
    """Adam step size; constant."""
    n_steps: int = 128
    """Steps per env per rollout (rollout = ``n_steps * n_envs``)."""
    batch_size: int = 256
    """Minibatch size of the PPO epochs."""
    n_epochs: int = 10
    """Passes over each rollout."""
    gamma: float = 1.0
    """Discount; 1 (SPEC.md section 9)."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_range: float = 0.2
    """PPO clip."""
    normalize_advantage: bool = True
    """Normalise advantages per minibatch."""
    ent_coef: float = 0.01
    """Entropy bonus: keeps ``report`` sampled while its advantage is still being learnt."""
    vf_coef: float = 0.5
    """Value-loss weight."""
    max_grad_norm: float = 0.5
    """Gradient-norm clip."""
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layers of the policy and value networks (``policy_kwargs``)."""
    n_envs: int = 16
    """Learning envs stepped together (``LeakDetectionVecEnv``)."""
    reward_scale: float = 1e-3
    """Learning rewards are multiplied by this."""
    train_max_steps: int = 30
    """``max_steps`` of learning episodes (see `DQNConfig.train_max_steps`)."""
    time_feature: bool = True
    """Append the time feature (see `DQNConfig.time_feature`)."""
    train_reward: str = "realised"
    """The reward it learns from: ``"realised"`` or ``"expected"`` (see `DQNConfig.train_reward`)."""
    warm_start_teacher: str = ""
    """A deterministic reference policy (e.g. ``"seek"``) whose play initialises the policy and
    value nets before PPO learns from the reward (behaviour cloning with DAgger rounds,
    `baselines.imitation.warm_start`); ``""``: none, PPO starts from random weights."""
    warm_start_steps: int = 0
    """Env steps of the warm start's play (whole episodes, at least 64 per collection: a few per
    cent more are played at tens of thousands); they are not learning steps and do not count in
    the learning budget (rows record the steps played apart)."""
    warm_start_rounds: int = 3
    """DAgger rounds of the warm start after the teacher's own play."""
    warm_start_epochs: int = 10
    """Passes over the warm start's pairs after each of its collections."""

    _own_fields: ClassVar[tuple[str, ...]] = (
        *ENV_FIELDS, "warm_start_teacher", "warm_start_steps", "warm_start_rounds", "warm_start_epochs")

    def __post_init__(self) -> None:
        super().__post_init__()
        for name, low in (("warm_start_steps", 0), ("warm_start_rounds", 0), ("warm_start_epochs", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}; got {value!r}")
        if not isinstance(self.warm_start_teacher, str):
            raise ValueError(f"warm_start_teacher must be a reference policy's name or ''; got "
                             f"{self.warm_start_teacher!r}")
        if bool(self.warm_start_teacher) != bool(self.warm_start_steps):
            raise ValueError("warm_start_teacher and warm_start_steps go together: give both (a teacher and "
                             f"steps >= 1) or neither; got {self.warm_start_teacher!r} and {self.warm_start_steps}")
        if self.warm_start_teacher:
            from baselines.imitation import check_teacher

            check_teacher(self.warm_start_teacher, "warm_start_teacher")
            if self.warm_start_rounds >= self.warm_start_steps:
                raise ValueError(f"warm_start_rounds must be below warm_start_steps ({self.warm_start_steps}): each "
                                 f"of the 1 + rounds collections needs a step; got {self.warm_start_rounds}")


@dataclass(frozen=True)
class RecurrentPPOConfig(_Config):
    """sb3-contrib RecurrentPPO (LSTM policy): it can count steps and remember past evidence."""

    algo: ClassVar[str] = "recurrent_ppo"
    learning_rate: float = 3e-4
    """Adam step size; constant."""
    n_steps: int = 128
    """Steps per env per rollout."""
    batch_size: int = 256
    """Minibatch size of the PPO epochs."""
    n_epochs: int = 10
    """Passes over each rollout."""
    gamma: float = 1.0
    """Discount; 1 (SPEC.md section 9)."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_range: float = 0.2
    """PPO clip."""
    normalize_advantage: bool = True
    """Normalise advantages per minibatch."""
    ent_coef: float = 0.01
    """Entropy bonus."""
    vf_coef: float = 0.5
    """Value-loss weight."""
    max_grad_norm: float = 0.5
    """Gradient-norm clip."""
    net_arch: tuple[int, ...] = (64,)
    """Hidden layers after the LSTM (``policy_kwargs``)."""
    lstm_hidden_size: int = 64
    """LSTM width (``policy_kwargs``)."""
    n_lstm_layers: int = 1
    """Stacked LSTM layers (``policy_kwargs``)."""
    n_envs: int = 16
    """Learning envs stepped together."""
    reward_scale: float = 1e-3
    """Learning rewards are multiplied by this."""
    train_max_steps: int = 30
    """``max_steps`` of learning episodes (see `DQNConfig.train_max_steps`)."""
    time_feature: bool = True
    """Append the time feature (see `DQNConfig.time_feature`)."""
    train_reward: str = "realised"
    """The reward it learns from: ``"realised"`` or ``"expected"`` (see `DQNConfig.train_reward`)."""

    _policy_fields: ClassVar[tuple[str, ...]] = ("net_arch", "lstm_hidden_size", "n_lstm_layers")


SB3Config = DQNConfig | QRDQNConfig | PPOConfig | RecurrentPPOConfig

CONFIGS: dict[str, type[_Config]] = {c.algo: c for c in (DQNConfig, QRDQNConfig, PPOConfig, RecurrentPPOConfig)}
"""Config class of each algorithm name."""


def config_from_dict(data: dict[str, Any]) -> SB3Config:
    """The config of ``data["algo"]`` (``dqn``, ``qrdqn``, ``ppo``, ``recurrent_ppo``)."""
    algo = data.get("algo")
    if algo not in CONFIGS:
        raise ValueError(f"algo {algo!r} is unknown; choose one of {', '.join(CONFIGS)}")
    return CONFIGS[algo].from_dict(data)


def load_config(path: str | Path) -> SB3Config:
    """Read a config written by `baselines.tune` (a JSON object with ``algo``).

    A file may hold ``{"config": {...}, ...}`` (the tuner's record); then the inner dict is read.
    """
    data = json.loads(Path(path).read_text())
    return config_from_dict(data.get("config", data))
