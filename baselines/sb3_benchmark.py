"""SB3 VecEnv speed: ``python -m baselines.sb3_benchmark [--quick]``.

Compares ``leak_env.sb3.LeakDetectionVecEnv`` (one batched call per step) with SB3's
``DummyVecEnv`` of ``LeakDetectionEnv`` s (a Python loop over single envs), two ways:
raw ``step`` throughput under random actions (1/6 reports, so resets are counted), and
PPO's ``learn`` throughput (rollouts and updates) with `baselines.sb3_configs.PPOConfig`.
One thread (`baselines.sb3_agents.single_thread`), CPU. Prints the figures; writes nothing.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

from baselines.sb3_agents import make_learning_env, make_model, single_thread
from baselines.sb3_configs import PPOConfig
from leak_env.env import LeakDetectionEnv
from leak_env.sb3 import LeakDetectionVecEnv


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


def ppo_rate(config: PPOConfig, env_kwargs: dict, vec_env: str, timesteps: int) -> float:
    """Env-steps per second of ``PPO.learn`` (rollouts and updates together)."""
    model = make_model(config, make_learning_env(config, env_kwargs, vec_env), seed=0)
    model.learn(config.n_steps * config.n_envs)  # warm-up rollout
    start = time.perf_counter()
    model.learn(timesteps, reset_num_timesteps=False)
    return timesteps / (time.perf_counter() - start)


def main() -> None:
    """Print the benchmark figures."""
    from leak_env.cli_help import HelpFormatter

    parser = argparse.ArgumentParser(prog="python -m baselines.sb3_benchmark", description=__doc__,
                                     formatter_class=HelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    parser.add_argument("--representation", default="prob", help="observation of the envs stepped")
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
            dummy = step_rate(DummyVecEnv([lambda kw=kw: LeakDetectionEnv(**kw) for _ in range(n)]), steps)
            ours = step_rate(LeakDetectionVecEnv(n, **kw), steps)
            print(f"{size}x{size:<3} {n:>6} {dummy:>12,.0f} {ours:>20,.0f} {ours / dummy:>8.1f}x")
    timesteps = 8_192 if args.quick else 65_536
    print(f"PPO.learn, {timesteps:,} env-steps, defaults of PPOConfig except n_envs")
    for size in (3, 5):
        kw = dict(rows=size, cols=size, representation=rep)
        for n in (16, 64):
            config = replace(PPOConfig(), n_envs=n, n_steps=max(4_096 // n, 16))
            dummy = ppo_rate(config, kw, "dummy", timesteps)
            ours = ppo_rate(config, kw, "batched", timesteps)
            print(f"{size}x{size:<3} {n:>6} {dummy:>12,.0f} {ours:>20,.0f} {ours / dummy:>8.1f}x")


if __name__ == "__main__":
    main()
