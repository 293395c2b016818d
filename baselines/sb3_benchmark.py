"""SB3 speed: ``python -m baselines.sb3_benchmark [--quick]``.

Two tables. Raw ``step`` throughput under random actions (1/6 reports, so resets are counted)
of ``leak_env.sb3.LeakDetectionVecEnv`` (one batched call per step, lean info) against SB3's
``DummyVecEnv`` of ``LeakDetectionEnv`` s (a Python loop over single envs). Then the
learners' training throughput: PPO (16 envs, n_steps 256, batch 256, 4 epochs, 64x64) and DQN
(1 env and 16 envs, `baselines.sb3_configs.DQNConfig` otherwise) learning on the env the SB3
learners learn on (`baselines.sb3_agents.make_learning_env`, 5x5 ``ego_2``), against the same
algorithm and config on CartPole-v1 in SB3's DummyVecEnv, measured in the same run; the goal is
a ratio of at least 1. A third column pads CartPole to the learners' observation size and action
count (`PaddedCartPole`): torch's cost grows with both, so that ratio isolates the env side.
One thread (`baselines.sb3_agents.single_thread`), CPU. Prints the
figures (best of ``--repeats`` alternated timings); writes nothing.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor

from baselines.sb3_agents import make_learning_env, make_model, single_thread
from baselines.sb3_configs import DQNConfig, PPOConfig, SB3Config
from leak_env.env import LeakDetectionEnv
from leak_env.sb3 import LeakDetectionVecEnv

LEARNERS_ENV = dict(rows=5, cols=5, scenario="corr_corr", representation="ego_2")
"""The task of the training table: the SB3 learners' 5x5 ``ego_2`` env."""


def step_rate(venv: VecEnv, steps: int) -> float:
    """Env-steps per second of ``venv`` under uniformly random actions."""
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 6, size=(steps + 1, venv.num_envs))
    venv.seed(0)
    venv.reset()
    venv.step(actions[0])  # compile and warm outside the timing
    start = time.perf_counter()
    for a in actions[1:]:
        venv.step(a)
    return venv.num_envs * steps / (time.perf_counter() - start)


def learn_rate(config: SB3Config, venv: VecEnv, timesteps: int) -> float:
    """Env-steps per second of ``model.learn`` on ``venv`` (rollouts and updates together)."""
    model = make_model(config, venv, seed=0)
    warm = max(config.n_envs * getattr(config, "n_steps", 1), getattr(config, "learning_starts", 0) + 64)
    model.learn(warm)  # compile, fill the replay buffer past learning_starts, first rollout
    start = time.perf_counter()
    model.learn(timesteps, reset_num_timesteps=False)
    return timesteps / (time.perf_counter() - start)


def cartpole(n_envs: int, padded_to: tuple[int, int] | None = None) -> VecEnv:
    """CartPole-v1 as SB3 learns on it by default: a monitored DummyVecEnv.

    ``padded_to``: (observation size, action count) of a `PaddedCartPole`, or None for the plain one.
    """

    def make() -> gym.Env:
        env = gym.make("CartPole-v1")
        return env if padded_to is None else PaddedCartPole(env, *padded_to)
    return VecMonitor(DummyVecEnv([make for _ in range(n_envs)]))


class PaddedCartPole(gym.Wrapper):
    """CartPole with the learners' network shape: observations padded to ``size``, more actions.

    The 4 observations are followed by constants 0.5; action ``a`` pushes as ``a % 2``.
    """

    def __init__(self, env: gym.Env, size: int, n_actions: int) -> None:
        super().__init__(env)
        self.size = size
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (size,), np.float32)
        self.action_space = gym.spaces.Discrete(n_actions)

    def _pad(self, obs: np.ndarray) -> np.ndarray:
        out = np.full(self.size, 0.5, np.float32)
        out[:4] = obs
        return out

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset CartPole; padded observation."""
        obs, info = self.env.reset(**kwargs)
        return self._pad(obs), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step CartPole with ``action % 2``; padded observation."""
        obs, reward, terminated, truncated, info = self.env.step(int(action) % 2)
        return self._pad(obs), float(reward), terminated, truncated, info


def main() -> None:
    """Print the benchmark figures."""
    from leak_env.cli_help import HelpFormatter

    parser = argparse.ArgumentParser(prog="python -m baselines.sb3_benchmark", description=__doc__,
                                     formatter_class=HelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    parser.add_argument("--representation", default="prob", help="observation of the envs stepped")
    parser.add_argument("--repeats", type=int, default=2, help="learn() timings per learner and env (best kept)")
    args = parser.parse_args()
    single_thread()
    rep = args.representation
    step_budget = 2_000 if args.quick else 20_000
    print(f"representation {rep}, one thread; env-steps per second (higher is better)")
    print(f"{'grid':>5} {'n_envs':>6} {'DummyVecEnv':>12} {'LeakDetectionVecEnv':>20} {'speed-up':>9}")
    for size in (3, 5):
        kw = dict(rows=size, cols=size, representation=rep, max_steps=200)
        for n in (1, 16, 64):
            steps = max(step_budget // n, 20)
            dummy = step_rate(DummyVecEnv([lambda kw=kw: LeakDetectionEnv(**kw, info="lean") for _ in range(n)]), steps)
            ours = step_rate(LeakDetectionVecEnv(n, **kw), steps)
            print(f"{size}x{size:<3} {n:>6} {dummy:>12,.0f} {ours:>20,.0f} {ours / dummy:>8.1f}x")
    scale = 1 if args.quick else 4
    learners = [
        ("PPO", replace(PPOConfig(), n_envs=16, n_steps=256, batch_size=256, n_epochs=4), 16_384 * scale),
        ("DQN", DQNConfig(), 2_000 * scale),
        ("DQN", replace(DQNConfig(), n_envs=16), 8_000 * scale),
    ]
    print("learn() on the learners' 5x5 ego_2 env vs CartPole-v1, env-steps per second; goal ratio >= 1")
    shape = make_learning_env(DQNConfig(), LEARNERS_ENV)
    padded_to = (shape.observation_space.shape[0], int(shape.action_space.n))
    print(f"{'learner':>7} {'n_envs':>6} {'steps':>7} {'leak env':>9} {'CartPole':>9} {'ratio':>6} "
          f"{f'CartPole {padded_to[0]}x{padded_to[1]}':>15} {'ratio':>6}")
    for name, config, timesteps in learners:
        # Alternated, best of each: on a shared machine the load shifts within a minute.
        ours = theirs = padded = 0.0
        for _ in range(args.repeats):
            ours = max(ours, learn_rate(config, make_learning_env(config, LEARNERS_ENV), timesteps))
            theirs = max(theirs, learn_rate(config, cartpole(config.n_envs), timesteps))
            padded = max(padded, learn_rate(config, cartpole(config.n_envs, padded_to), timesteps))
        print(f"{name:>7} {config.n_envs:>6} {timesteps:>7,} {ours:>9,.0f} {theirs:>9,.0f} {ours / theirs:>6.2f} "
              f"{padded:>15,.0f} {ours / padded:>6.2f}")


if __name__ == "__main__":
    main()
