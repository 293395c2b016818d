"""A short episode, printed, then the throughput benchmark: ``python -m leak_env.demo``."""

from __future__ import annotations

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


if __name__ == "__main__":
    show_episode()
    benchmark.main()
