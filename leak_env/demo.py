"""A short episode, printed, in seconds: ``python -m leak_env.demo`` (``--benchmark`` then times the envs)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import gymnasium as gym

import leak_env  # noqa: F401  (registers LeakDetection-v0)
from leak_env import ACTION_NAMES, benchmark


def show_episode(seed: int = 0) -> None:
    """Fly to the centre of a 3x3 grid, sense five times, report; print every step."""
    env = gym.make("LeakDetection-v0", rows=3, cols=3, representation="ego_1", render_mode="ansi")
    _, info = env.reset(seed=seed)
    print(f"start at {info['position']}\n{env.render()}")
    y, x = info["position"]
    plan = [1 if y < 1 else 0] * abs(1 - y) + [2 if x < 1 else 3] * abs(1 - x)
    total = 0.0
    for action in [*plan, 4, 4, 4, 4, 4, 5]:
        _, reward, terminated, _, info = env.step(action)
        total += reward
        top = info["leak_belief"].max()
        print(f"t={info['t']} {ACTION_NAMES[action]:>6} reward {reward:>7.0f}  max belief {top:.3f}")
        if terminated:
            break
    print(env.render())
    print(f"outcome {info['outcome']}: declared {info['declared']}, leak {info['leak']}, return {total:.0f}\n")


def main(argv: Sequence[str] | None = None) -> None:
    """Parse the command line, show the episode, then (with ``--benchmark``) time the env."""
    from leak_env.cli_help import HelpFormatter

    parser = argparse.ArgumentParser(prog="python -m leak_env.demo", description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="seed of the episode shown")
    parser.add_argument("--benchmark", action="store_true",
                        help="then time the envs (python -m leak_env.benchmark: minutes; with --quick seconds)")
    parser.add_argument("--quick", action="store_true", help="the benchmark's short form")
    args = parser.parse_args(argv)
    show_episode(args.seed)
    if args.benchmark:
        benchmark.main(["--quick"] if args.quick else [])


if __name__ == "__main__":
    main()
