"""Env-step throughput: ``python -m leak_env.benchmark [--quick]``.

Random actions, reports included (so resets are counted), one process. Prints env-steps per
second of wall time and per second of CPU time (all threads: the vector env's kernel uses
numba's thread pool) for the single Gymnasium env and for the native vector env, with the full
info (the default) and the learners' ``info="lean"``, the resident memory of the process, and
each goal of the throughput issue with the measured figure's ratio to it. Each figure is the
best of ``--repeats`` timings (a shared 2-core machine's speed shifts within a minute: single
runs of the same code scattered by 40%). On a busy machine the CPU figure is the one to compare.
"""

from __future__ import annotations

import argparse
import resource
import time

import gymnasium as gym
import numpy as np

import leak_env  # noqa: F401  (registers LeakDetection-v0)

GOALS = {("single", 5, "full"): 50_000, ("vector", 5, "lean"): 500_000, ("vector", 10, "lean"): 100_000}
"""Env-steps per second the throughput issue asks for (single env: steps per second)."""


def single_env_rate(rows: int, cols: int, steps: int, representation: str, info: str = "full") -> tuple[float, float]:
    """(wall, CPU) steps per second of ``gymnasium.make`` (with its default wrappers)."""
    env = gym.make("LeakDetection-v0", rows=rows, cols=cols, representation=representation, info=info)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 6, size=steps)
    env.reset(seed=0)
    start, cpu = time.perf_counter(), time.process_time()
    for a in actions:
        _, _, terminated, _, _ = env.step(int(a))
        if terminated:
            env.reset()
    return steps / (time.perf_counter() - start), steps / (time.process_time() - cpu)


def vector_env_rate(
    rows: int, cols: int, batch: int, steps: int, representation: str, info: str = "full",
) -> tuple[float, float]:
    """(wall, CPU) env-steps per second of ``gymnasium.make_vec`` (native, SAME_STEP autoreset)."""
    env = gym.make_vec("LeakDetection-v0", num_envs=batch, rows=rows, cols=cols, representation=representation,
                       info=info)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 6, size=(steps, batch))
    env.reset(seed=0)
    env.step(actions[0])  # compile outside the timing
    start, cpu = time.perf_counter(), time.process_time()
    for a in actions[1:]:
        env.step(a)
    done = batch * (steps - 1)
    return done / (time.perf_counter() - start), done / (time.process_time() - cpu)


def main(argv: list[str] | None = None) -> None:
    """Print the benchmark figures."""
    from leak_env.cli_help import HelpFormatter

    parser = argparse.ArgumentParser(prog="python -m leak_env.benchmark", description=__doc__,
                                     formatter_class=HelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    parser.add_argument("--representation", default="ego_2", help="observation of the envs stepped")
    parser.add_argument("--repeats", type=int, default=3, help="timings per figure (the best is printed)")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be at least 1; got {args.repeats}")
    single_steps = 2_000 if args.quick else 20_000
    vec_steps = 20 if args.quick else 200
    rep = args.representation
    print(f"representation {rep}, random actions (1/6 reports), one process")
    measured: dict[tuple[str, int, str], float] = {}
    for info in ("full", "lean"):
        for rows in (3, 5, 10):
            single_env_rate(rows, rows, 50, rep, info)  # compile outside the timing
            wall, cpu = max(single_env_rate(rows, rows, single_steps, rep, info) for _ in range(args.repeats))
            measured["single", rows, info] = wall
            print(f"single env   {rows:>2}x{rows:<2}            info={info:<4} {wall:>12,.0f} steps/s "
                  f"({cpu:,.0f} per CPU-s)")
    for info in ("full", "lean"):
        for rows in (3, 5, 10):
            wall, cpu = max(vector_env_rate(rows, rows, 1024, vec_steps, rep, info) for _ in range(args.repeats))
            measured["vector", rows, info] = wall
            print(f"vector env   {rows:>2}x{rows:<2} batch 1024 info={info:<4} {wall:>12,.0f} env-steps/s "
                  f"({cpu:,.0f} per CPU-s)")
    if rep == "ego_2":
        for (kind, rows, info), goal in GOALS.items():
            ratio = measured[kind, rows, info] / goal
            print(f"goal: {kind} env {rows}x{rows} info={info} >= {goal:,} per s: {ratio:.2f}x "
                  f"({'met' if ratio >= 1 else 'not met'})")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory of this process: {rss:,.0f} MB")


if __name__ == "__main__":
    main()
