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
The last three columns split each step of ``learn`` on the leak env, plain and padded CartPole: the
microseconds spent inside the env stack's ``step_wait`` (env, VecMonitor and the learners'
wrappers, `Stopwatch`), against the rest (SB3's loop, torch's forward and backward passes).
One thread (`baselines.sb3_agents.single_thread`), CPU. The three envs of a row learn side by
side in ``--rounds`` interleaved chunks (`learn_rates`); the step table times each env once.
``--arithmetic`` prints instead each `baselines.arithmetic` mode's learning rate and the digest
of the trained parameters (PPO and DQN on 16 envs, a fresh process per run, interleaved): what
pinning costs and whether it changes the bytes on this CPU. ``--scale`` prints instead PPO's
learning rate by ``n_envs`` (16, 256 and 1,024 envs,
`SCALE_CONFIGS`) on the same env, interleaved, with each step split into the env, the rest of the
rollout (SB3's loop, the policy's forward pass and sampling) and the update (``model.train``:
PPO's epochs of forward and backward passes and Adam steps).
Prints the figures; writes nothing.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecMonitor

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


class Stopwatch(VecEnvWrapper):
    """Pass-through VecEnv wrapper that adds up the seconds spent in the wrapped ``step_wait``."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.seconds = 0.0

    def reset(self) -> Any:
        """Reset the wrapped env (not timed)."""
        return self.venv.reset()

    def step_wait(self) -> Any:
        """Step the wrapped env, timed."""
        start = time.perf_counter()
        out = self.venv.step_wait()
        self.seconds += time.perf_counter() - start
        return out


class TrainStopwatch:
    """Adds up the seconds ``model.train`` takes (the update between rollouts) once installed on ``model``."""

    def __init__(self, model: Any) -> None:
        self.seconds = 0.0
        self._train = model.train
        model.train = self  # SB3's learn calls self.train(): the instance attribute shadows the method

    def __call__(self, *args: Any, **kwargs: Any) -> None:
        """Run the model's own ``train``, timed."""
        start = time.perf_counter()
        self._train(*args, **kwargs)
        self.seconds += time.perf_counter() - start


def learn_rates(
    config: SB3Config, venvs: dict[str, VecEnv], timesteps: int, rounds: int
) -> dict[str, tuple[float, float, float]]:
    """``model.learn`` on each of ``venvs``, interleaved: env-steps/s, env and update microseconds per env-step.

    One model per env learns ``timesteps`` in ``rounds`` chunks (`interleaved_rates`, one config).
    """
    return interleaved_rates({name: (config, venv) for name, venv in venvs.items()}, timesteps, rounds)


def interleaved_rates(
    runs: dict[str, tuple[SB3Config, VecEnv]], timesteps: int, rounds: int
) -> dict[str, tuple[float, float, float]]:
    """``model.learn`` of each (config, env) of ``runs``, interleaved: env-steps/s, env and update us per env-step.

    One model per run learns ``timesteps`` in ``rounds`` chunks, the models taking turns, so a
    shift of a shared machine's speed (2x within minutes on the 2-core machines) falls on every
    run alike. The rate counts rollouts and updates together; the first microseconds per env-step
    are those spent inside the env's ``step_wait``, the second those spent in ``model.train``
    (`TrainStopwatch`).
    """
    chunk = timesteps // rounds
    if chunk < 1:
        raise ValueError(f"rounds must be at most timesteps ({timesteps}); got {rounds}")
    models, watches, updates = {}, {}, {}
    for name, (config, venv) in runs.items():
        watches[name] = Stopwatch(venv)
        models[name] = make_model(config, watches[name], seed=0)
        updates[name] = TrainStopwatch(models[name])
        warm = max(config.n_envs * getattr(config, "n_steps", 1), getattr(config, "learning_starts", 0) + 64)
        models[name].learn(warm)  # compile, fill the replay buffer past learning_starts, first rollout
        watches[name].seconds = updates[name].seconds = 0.0
    seconds, steps = dict.fromkeys(runs, 0.0), dict.fromkeys(runs, 0)
    for _ in range(rounds):
        for name, model in models.items():
            before, start = model.num_timesteps, time.perf_counter()
            model.learn(chunk, reset_num_timesteps=False)  # PPO rounds up to whole rollouts: count them
            seconds[name] += time.perf_counter() - start
            steps[name] += model.num_timesteps - before
    return {name: (steps[name] / seconds[name], watches[name].seconds / steps[name] * 1e6,
                   updates[name].seconds / steps[name] * 1e6) for name in runs}


SCALE_CONFIGS = {
    16: replace(PPOConfig(), n_envs=16, n_steps=128, batch_size=256, n_epochs=10),
    256: replace(PPOConfig(), n_envs=256, n_steps=16, batch_size=1024, n_epochs=4),
    1024: replace(PPOConfig(), n_envs=1024, n_steps=16, batch_size=4096, n_epochs=4),
}
"""PPO by ``n_envs`` in ``--scale``: compare's 16-env setting and the large-batch ones (16-step rollouts)."""


def scale_table(timesteps: int, rounds: int, latents: str = "episode") -> None:
    """Print PPO's learning env-steps/s by ``n_envs`` on the learners' 5x5 env, interleaved in one run."""
    env_kwargs = {**LEARNERS_ENV, "latents": latents}
    runs = {n: (config, make_learning_env(config, env_kwargs)) for n, config in SCALE_CONFIGS.items()}
    rates = interleaved_rates(runs, timesteps, rounds)
    base = rates[16][0]
    print(f"PPO learn() by n_envs, 5x5 ego_2, latents={latents}, {timesteps:,} env-steps each, one thread")
    print(f"{'n_envs':>6} {'n_steps':>7} {'batch':>6} {'epochs':>6} {'env-steps/s':>12} {'vs 16 envs':>10} "
          f"{'us/step env+rollout+update':>27}")
    for n, (config, _) in runs.items():
        rate, env_us, update_us = rates[n]
        rollout_us = 1e6 / rate - env_us - update_us
        print(f"{n:>6} {config.n_steps:>7} {config.batch_size:>6} {config.n_epochs:>6} {rate:>12,.0f} "
              f"{rate / base:>9.1f}x {f'{env_us:.1f}+{rollout_us:.1f}+{update_us:.1f}':>27}")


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


ARITHMETIC_MODES = ("default", "avx2")
"""The `baselines.arithmetic` modes ``--arithmetic`` compares."""


def arithmetic_child(algo: str, timesteps: int) -> None:
    """Learn ``timesteps`` on 3x3 ``ego_0``; print the rate, parameter digest and ATen's capability.

    Run in a fresh process whose arithmetic `arithmetic_table` pinned before torch loaded.
    """
    import hashlib

    import torch

    single_thread()
    config = (replace(PPOConfig(), n_envs=16, n_steps=128, batch_size=256, n_epochs=10) if algo == "ppo"
              else replace(DQNConfig(), n_envs=16, train_freq=1, gradient_steps=1))
    model = make_model(config, make_learning_env(config, dict(rows=3, cols=3, representation="ego_0")), seed=0)
    model.learn(2048)  # compile and warm outside the timing
    start = time.perf_counter()
    model.learn(timesteps, reset_num_timesteps=False)
    rate = (model.num_timesteps - 2048) / (time.perf_counter() - start)
    digest = hashlib.sha256(b"".join(p.detach().numpy().tobytes() for p in model.policy.parameters())).hexdigest()
    print(f"{rate:.1f} {digest[:16]} {torch.backends.cpu.get_cpu_capability()}")


def arithmetic_table(timesteps: int, rounds: int) -> None:
    """Print each mode's learning rate (median of ``rounds``, interleaved) and trained-parameter digest."""
    import subprocess
    import sys

    print(f"torch arithmetic modes, 3x3 ego_0, {timesteps:,} env steps, one thread, each run a fresh process, "
          f"{rounds} interleaved rounds")
    print(f"{'learner':>7} {'mode':>8} {'env-steps/s (median)':>21} {'vs default':>10} {'ATen':>7}  parameters")
    for algo in ("ppo", "dqn"):
        runs: dict[str, list[tuple[float, str, str]]] = {m: [] for m in ARITHMETIC_MODES}
        for _ in range(rounds):
            for mode in ARITHMETIC_MODES:
                code = (f"from baselines.arithmetic import pin_torch_arithmetic; pin_torch_arithmetic({mode!r}); "
                        "from baselines.sb3_benchmark import arithmetic_child; "  # it imports torch
                        f"arithmetic_child({algo!r}, {timesteps})")
                out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
                rate, digest, capability = out.stdout.split()
                runs[mode].append((float(rate), digest, capability))
        base = float(np.median([r[0] for r in runs["default"]]))
        for mode, results in runs.items():
            rate = float(np.median([r[0] for r in results]))
            digests = sorted({r[1] for r in results})
            print(f"{algo:>7} {mode:>8} {rate:>21,.0f} {rate / base:>9.2f}x {results[0][2]:>7}  {' '.join(digests)}")


def main() -> None:
    """Print the benchmark figures."""
    from leak_env.cli_help import HelpFormatter

    parser = argparse.ArgumentParser(prog="python -m baselines.sb3_benchmark", description=__doc__,
                                     formatter_class=HelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    parser.add_argument("--representation", default="prob", help="observation of the envs stepped")
    parser.add_argument("--rounds", type=int, default=8, help="interleaved learn() chunks per learner and env")
    parser.add_argument("--scale", action="store_true",
                        help="only PPO's learning rate by n_envs (16, 256, 1024), interleaved")
    parser.add_argument("--latents", choices=("episode", "step"), default="episode",
                        help="Mother Nature's reading of --scale's env")
    parser.add_argument("--arithmetic", action="store_true",
                        help="only torch's arithmetic modes (baselines.arithmetic): rate and trained bytes of each")
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error(f"--rounds must be an integer >= 1; got {args.rounds}")
    single_thread()
    if args.scale:
        scale_table(32_768 if args.quick else 262_144, 2 if args.quick else args.rounds, args.latents)
        return
    if args.arithmetic:
        arithmetic_table(4_096 if args.quick else 12_288, 1 if args.quick else 3)
        return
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
          f"{f'CartPole {padded_to[0]}x{padded_to[1]}':>15} {'ratio':>6} "
          f"{'us/step env+rest':>17} {'CartPole':>10} {'padded':>10}")
    for name, config, timesteps in learners:
        venvs = {"ours": make_learning_env(config, LEARNERS_ENV), "theirs": cartpole(config.n_envs),
                 "padded": cartpole(config.n_envs, padded_to)}
        rates = learn_rates(config, venvs, timesteps, 2 if args.quick else args.rounds)
        ours, theirs, padded = rates["ours"], rates["theirs"], rates["padded"]
        print(f"{name:>7} {config.n_envs:>6} {timesteps:>7,} {ours[0]:>9,.0f} {theirs[0]:>9,.0f} "
              f"{ours[0] / theirs[0]:>6.2f} {padded[0]:>15,.0f} {ours[0] / padded[0]:>6.2f} "
              f"{_split(ours):>17} {_split(theirs):>10} {_split(padded):>10}")


def _split(timing: tuple[float, float, float]) -> str:
    """``env+rest`` microseconds per env-step of a `learn_rates` timing."""
    rate, env_us, _ = timing
    return f"{env_us:.0f}+{1e6 / rate - env_us:.0f}"


if __name__ == "__main__":
    main()
