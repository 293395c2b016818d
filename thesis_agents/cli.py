r"""``python -m thesis_agents run ...``: thesis runs from the command line, with a summary.

Example (thesis Set A, 3x3 ``ego_0``, ten runs batched)::

    python -m thesis_agents run --rows 3 --cols 3 --representation ego_0 --runs 10 \\
        --learning-episodes 50000 --block 5000 --test-episodes 100 --gamma 0.99 --out rows.csv

Rows go to ``--out`` (CSV) when given; the summary compares the last test block with
reporting at once, the return of a policy that reports the (uniform) belief's argmax at t=0.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numba
import numpy as np

from leak_env.cli_help import HelpFormatter
from leak_env.evaluation import bootstrap_ci
from leak_env.model import LATENT_READINGS
from thesis_agents.config import AgentConfig, Protocol
from thesis_agents.runner import run_lanes


def block_summary(tests: list[dict[str, Any]]) -> dict[str, float]:
    """Mean over runs of the test return, and pooled outcome rates and action counts."""
    seeds = sorted({r["run_seed"] for r in tests})
    per_run = np.array([np.mean([r["return"] for r in tests if r["run_seed"] == s]) for s in seeds])
    outcome = np.array([r["outcome"] for r in tests])
    return {
        "runs": len(seeds), "per_run": per_run, "mean_return": float(per_run.mean()),
        "abort": float(np.mean(outcome == "abort")), "correct": float(np.mean(outcome == "correct")),
        "sense": float(np.mean([r["sense"] for r in tests])), "move": float(np.mean([r["move"] for r in tests])),
        "length": float(np.mean([r["length"] for r in tests])),
    }


def report_at_once(rows: int, cols: int, wrong: float = -1000.0, correct: float = 0.0) -> float:
    """Expected return of reporting at t=0 (a uniformly random cell): -1000 * (1 - 1/N)."""
    cells = rows * cols
    return correct / cells + wrong * (1.0 - 1.0 / cells)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line (defaults: thesis Sets A/B with 10 runs)."""
    parser = argparse.ArgumentParser(prog="python -m thesis_agents", description=__doc__,
                                     formatter_class=HelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="run thesis learners and print a summary", formatter_class=HelpFormatter)
    p.add_argument("--rows", type=int, default=3, help="grid rows")
    p.add_argument("--cols", type=int, default=3, help="grid columns")
    p.add_argument("--representation", default="ego_0", help="ego_<v>, ego_full, prob, entropy or bins_<k>")
    p.add_argument("--scenario", default="corr_corr", help="the DPN sensor model (SPEC.md section 3)")
    p.add_argument("--max-steps", type=int, default=1000, help="abort budget (Set C: 2500)")
    p.add_argument("--latents", choices=LATENT_READINGS, default="episode",
                   help="Mother Nature's sensor latents: drawn once per episode (reading A) or every step (reading B; "
                   "SPEC.md section 2)")
    p.add_argument("--learner", choices=("linear", "tabular"), default=None,
                   help="default: tabular for bins_<k>, linear otherwise")
    p.add_argument("--runs", type=int, default=10, help="independent runs, batched in lanes")
    p.add_argument("--first-seed", type=int, default=0, help="run seeds are first-seed .. first-seed+runs-1")
    p.add_argument("--learning-episodes", type=int, default=50_000, help="learning episodes per run")
    p.add_argument("--block", type=int, default=5_000, help="learning episodes between test blocks")
    p.add_argument("--test-episodes", type=int, default=100, help="greedy test episodes per block")
    p.add_argument("--epsilon", type=float, default=0.05, help="exploration rate")
    p.add_argument("--gamma", type=float, default=0.99, help="discount factor")
    p.add_argument("--alpha", type=float, default=0.01, help="learning rate")
    p.add_argument("--threads", type=int, default=1,
                   help="numba threads while learning (see thesis_agents.run_lanes)")
    p.add_argument("--out", default=None, help="write every row to this CSV file")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; returns the exit status."""
    args = parse_args(argv)
    learner = args.learner or ("tabular" if args.representation.startswith("bins_") else "linear")
    try:
        config = AgentConfig(learner=learner, epsilon=args.epsilon, gamma=args.gamma, alpha=args.alpha)
        protocol = Protocol(learning_episodes=args.learning_episodes, test_every=args.block,
                            test_episodes=args.test_episodes)
        if args.runs < 1:
            raise ValueError(f"--runs must be >= 1; got {args.runs}")
        if not 1 <= args.threads <= numba.config.NUMBA_NUM_THREADS:
            raise ValueError(f"--threads must lie in 1..{numba.config.NUMBA_NUM_THREADS} (numba's threads on "
                             f"this machine); got {args.threads}")
        if args.out:
            _check_out(Path(args.out))
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    env_kwargs = {"rows": args.rows, "cols": args.cols, "representation": args.representation,
                  "scenario": args.scenario, "max_steps": args.max_steps, "latents": args.latents}
    seeds = list(range(args.first_seed, args.first_seed + args.runs))
    print(f"{learner} Q on {args.rows}x{args.cols} {args.representation}, {args.scenario}, latents {args.latents}, "
          f"gamma={config.gamma}, epsilon={config.epsilon}, alpha={config.alpha}, "
          f"{args.runs} runs x {args.learning_episodes} learning episodes, "
          f"{args.test_episodes} test episodes every {args.block}, max_steps={args.max_steps}")
    start, cpu = time.perf_counter(), time.process_time()
    rows: list[dict[str, Any]] = []
    try:
        for row in _progress(run_lanes(config, env_kwargs, seeds, protocol, args.threads), rows):
            rows.append(row)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    _summary(rows, args, wall, cpu)
    if args.out:
        _write_csv(rows, args.out)
        print(f"wrote {len(rows)} rows to {args.out}")
    return 0


def _progress(rows_iter: Any, seen: list[dict[str, Any]]) -> Any:
    block, tests = None, []
    for row in rows_iter:
        if row["kind"] == "test":
            if block is not None and row["block"] != block and tests:
                _print_block(block, tests, seen)
                tests = []
            block = row["block"]
            tests.append(row)
        yield row
    if tests:
        _print_block(block, tests, seen)


def _print_block(block: int, tests: list[dict[str, Any]], seen: list[dict[str, Any]]) -> None:
    s = block_summary(tests)
    learning = [r for r in seen if r["kind"] == "learning" and r["block"] == block]
    extra = ""
    if learning:
        steps = sum(r["steps"] for r in learning)
        extra = f"  learning {steps:,} steps in {learning[0]['wall_s']:.1f} s"
    episodes = tests[0]["learning_episodes"]
    print(f"block {block:>3} ({episodes:>7,} ep): test return {s['mean_return']:9.1f}  "
          f"abort {s['abort']:5.1%}  correct {s['correct']:5.1%}  "
          f"sense {s['sense']:6.1f}  move {s['move']:6.1f}{extra}", flush=True)


def _summary(rows: list[dict[str, Any]], args: argparse.Namespace, wall: float, cpu: float) -> None:
    tests = [r for r in rows if r["kind"] == "test"]
    learning = [r for r in rows if r["kind"] == "learning"]
    steps = sum(r["steps"] for r in learning)
    print(f"wall {wall:.1f} s, CPU {cpu:.1f} s, {steps:,} learning env-steps "
          f"({steps / max(wall, 1e-9):,.0f} per wall s)")
    baseline = report_at_once(args.rows, args.cols)
    if not tests:
        return
    last = max(r["block"] for r in tests)
    s = block_summary([r for r in tests if r["block"] == last])
    low, high = bootstrap_ci(s["per_run"], np.random.default_rng(0))
    print(f"last test block ({last}): mean return {s['mean_return']:.1f} "
          f"[95% bootstrap CI over {s['runs']} runs: {low:.1f}, {high:.1f}]; "
          f"report at once: {baseline:.1f}")
    print(f"  abort rate {s['abort']:.1%}, correct reports {s['correct']:.1%}, "
          f"per episode: {s['length']:.1f} actions, {s['sense']:.1f} sense, {s['move']:.1f} move")
    sizes = [r for r in learning if r["block"] == last]
    if sizes and "table_entries" in sizes[0]:
        from leak_env import table_entries_bound

        k = int(args.representation.split("_")[1])
        mean_entries = np.mean([r["table_entries"] for r in sizes])
        print(f"  table entries visited (mean over runs): {mean_entries:,.0f} of at most "
              f"{table_entries_bound(args.rows, args.cols, k):,}")


def _check_out(path: Path) -> None:
    """Refuse an ``--out`` the rows could not be written to, before hours of learning."""
    if path.is_dir():
        raise ValueError(f"--out {path} is a directory; give a file name, e.g. {path / 'rows.csv'}")
    if not path.parent.is_dir():
        raise ValueError(f"--out {path}: the folder {path.parent} does not exist")
    if not os.access(path.parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise ValueError(f"--out {path}: not writable")


def _write_csv(rows: list[dict[str, Any]], path: str) -> None:
    keys: list[str] = []
    for row in rows:
        keys.extend(k for k in row if k not in keys)
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
