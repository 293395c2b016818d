"""Thesis-learner throughput: ``python -m thesis_agents.benchmark [--quick] [--full]``.

Prints, per thesis configuration (grid, representation, learner), the learning throughput of
10 lanes in one process (microseconds of CPU per learning env-step, test blocks excluded), and
with ``--full`` the issue's two figures: one full thesis run on 5x5 ``ego_2`` (50,000 learning
+ 1,000 test episodes) and 10 such runs batched, wall and CPU seconds. The cost of all of
Sets A-C is what ``python -m studies run thesis`` records in its parts' ``meta.json`` (the
wall time of all the parts' jobs in one pool, and each job's); this script shows where it goes.
"""

from __future__ import annotations

import argparse
import time

from thesis_agents.config import SET_A, AgentConfig, Protocol
from thesis_agents.runner import run_lanes

CONFIGS = (
    (2, "bins_2"), (2, "bins_10"), (2, "ego_0"), (2, "ego_full"),
    (3, "bins_3"), (3, "prob"), (3, "ego_0"), (3, "ego_1"), (3, "ego_full"),
    (5, "ego_0"), (5, "ego_2"), (5, "ego_full"),
    (10, "ego_1"), (10, "ego_5"),
)
"""(grid side, representation) of the thesis's Sets A-C, one of each kind."""


def _learner(representation: str) -> str:
    return "tabular" if representation.startswith("bins_") else "linear"


def learning_rate(side: int, representation: str, episodes: int, lanes: int = 10) -> tuple[float, int]:
    """(CPU microseconds per learning env-step, env-steps) of one learning block of ``lanes`` lanes."""
    config = AgentConfig(learner=_learner(representation))
    env_kwargs = {"rows": side, "cols": side, "representation": representation,
                  "max_steps": 2500 if side == 10 else 1000}
    warm = Protocol(learning_episodes=2, test_every=2, test_episodes=0)
    list(run_lanes(config, env_kwargs, [0], warm))  # compile outside the timing
    protocol = Protocol(learning_episodes=episodes, test_every=episodes, test_episodes=0)
    start = time.process_time()
    rows = list(run_lanes(config, env_kwargs, list(range(lanes)), protocol))
    cpu = time.process_time() - start
    steps = sum(r["steps"] for r in rows if r["kind"] == "learning")
    return cpu / steps * 1e6, steps


def full_run(lanes: int) -> tuple[float, float, int]:
    """(wall s, CPU s, learning env-steps) of ``lanes`` full thesis runs on 5x5 ego_2 (Set A/B budget)."""
    env_kwargs = {"rows": 5, "cols": 5, "representation": "ego_2"}
    wall, cpu = time.perf_counter(), time.process_time()
    rows = list(run_lanes(AgentConfig(), env_kwargs, list(range(lanes)), SET_A))
    steps = sum(r["steps"] for r in rows if r["kind"] == "learning")
    return time.perf_counter() - wall, time.process_time() - cpu, steps


def main() -> None:
    """Print the benchmark figures."""
    from leak_env.cli_help import HelpFormatter

    parser = argparse.ArgumentParser(prog="python -m thesis_agents.benchmark", description=__doc__,
                                     formatter_class=HelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer episodes (a smoke run)")
    parser.add_argument("--full", action="store_true", help="also time the full 5x5 ego_2 runs")
    args = parser.parse_args()
    episodes = 50 if args.quick else 2_000
    print(f"learning blocks of {episodes} episodes x 10 lanes, gamma 0.99, one process")
    for side, rep in CONFIGS:
        us, steps = learning_rate(side, rep, episodes)
        print(f"{side:>2}x{side:<2} {rep:<9} {_learner(rep):<8} {us:6.2f} us CPU per env-step ({steps:,} steps)")
    if args.full:
        for lanes in (1, 10):
            wall, cpu, steps = full_run(lanes)
            print(f"5x5 ego_2, {lanes:>2} full thesis run(s) batched: wall {wall:.1f} s, CPU {cpu:.1f} s, "
                  f"{steps:,} learning env-steps")


if __name__ == "__main__":
    main()
