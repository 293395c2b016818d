"""One SB3 run from the command line, summarised: ``python -m baselines.sb3_run --algo dqn ...``.

Trains with `baselines.sb3_agents.train_and_evaluate` and prints, per test block, the mean
test return and the chance of a correct report with 95% bootstrap intervals over the bank,
and for the last block the paired difference to reporting at once (the same seeds, so the
same worlds). ``--config`` reads a committed config (``baselines/configs/*.json``); its
``env_kwargs`` (if any) give the defaults of the env arguments. Prints only; the study layer
stores rows. ``--json`` prints the last block's summary as one JSON line too.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.sb3_configs import CONFIGS, config_from_dict
from leak_env.cli_help import HelpFormatter
from leak_env.env import LeakDetectionEnv
from leak_env.evaluation import REPORT, TEST_BANK_START, bootstrap_ci, evaluate


class ReportAtOnce:
    """The trivial predictor: report in the first step (score ``-1000 * (1 - 1/N)``)."""

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, None]:
        """Always ``report``."""
        return np.full(len(observation), REPORT), None


def mean_ci(values: Sequence[float]) -> tuple[float, float, float]:
    """(mean, low, high): the mean with `leak_env.evaluation.bootstrap_ci`'s 95% interval (seed 0)."""
    return (float(np.mean(values)), *bootstrap_ci(values, np.random.default_rng(0)))


def summarise(tests: list[dict[str, Any]], baseline: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """Mean return, correct-report rate (with intervals), aborts, length; paired diff to ``baseline``."""
    ret = [r["return"] for r in tests]
    out: dict[str, Any] = {
        "episodes": len(tests),
        "return": mean_ci(ret),
        "correct": mean_ci([r["outcome"] == "correct" for r in tests]),
        "abort": float(np.mean([r["outcome"] == "abort" for r in tests])),
        "length": float(np.mean([r["length"] for r in tests])),
    }
    if baseline is not None:
        by_seed = {r["episode_seed"]: r["return"] for r in baseline}
        out["paired_diff"] = mean_ci([r["return"] - by_seed[r["episode_seed"]] for r in tests])
    return out


def _fmt(name: str, ci: tuple[float, float, float], digits: int = 1) -> str:
    return f"{name} {ci[0]:.{digits}f} [{ci[1]:.{digits}f}, {ci[2]:.{digits}f}]"


def build_parser() -> argparse.ArgumentParser:
    """The command line; building and parsing it imports no torch (`main` does, to train)."""
    parser = argparse.ArgumentParser(prog="python -m baselines.sb3_run", description=__doc__,
                                     formatter_class=HelpFormatter)
    parser.add_argument("--algo", choices=sorted(CONFIGS), help="defaults of this algorithm (or --config)")
    parser.add_argument("--config", type=Path, help="a JSON config (baselines/configs/*.json)")
    parser.add_argument("--set", nargs="*", default=[], metavar="FIELD=JSON", help="override config fields")
    parser.add_argument("--rows", type=int, help="grid rows (default: the config file's, else 3)")
    parser.add_argument("--cols", type=int, help="grid columns (default: the config file's, else 3)")
    parser.add_argument("--scenario", help="DPN sensor model (default: the config file's, else corr_corr)")
    parser.add_argument("--representation", help="observation (default: the config file's, else prob)")
    parser.add_argument("--max-steps", type=int, default=1000, help="of test episodes")
    parser.add_argument("--timesteps", type=int, help="learning env steps (default: the config file's, else 100k)")
    parser.add_argument("--eval-every", type=int, default=2_000, help="learning episodes per block")
    parser.add_argument("--seed", type=int, default=0, help="run seed")
    parser.add_argument("--test-episodes", type=int, default=500, help="test episodes per block")
    parser.add_argument("--log-dir", type=Path, help="SB3 CSV and TensorBoard logs")
    parser.add_argument("--json", action="store_true", help="also print the final summary as JSON")
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    """Train, test, print."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if (args.algo is None) == (args.config is None):
        parser.error("give exactly one of --algo and --config")
    for flag, minimum in (("--timesteps", 1), ("--eval-every", 1), ("--test-episodes", 1), ("--max-steps", 1),
                          ("--seed", 0)):
        value = getattr(args, flag[2:].replace("-", "_"))
        if value is not None and value < minimum:
            parser.error(f"{flag} must be an integer >= {minimum}; got {value}")

    try:
        record: dict[str, Any] = (json.loads(args.config.read_text()) if args.config
                                  else {"config": {"algo": args.algo}})
    except OSError as err:
        parser.error(f"--config {args.config}: {err.strerror}")
    except json.JSONDecodeError as err:
        parser.error(f"--config {args.config} is not valid JSON: {err}")
    data = dict(record.get("config", record))
    for item in args.set:
        key, sep, value = item.partition("=")
        try:
            data[key] = json.loads(value)
        except json.JSONDecodeError:
            sep = ""
        if not sep or not key:
            parser.error(f"--set wants FIELD=JSON (e.g. learning_rate=0.001); got {item!r}")
    try:
        config = config_from_dict(data)
    except (ValueError, TypeError) as err:
        parser.error(f"--set/--config: {err}")
    env_kwargs = {"rows": 3, "cols": 3, "scenario": "corr_corr", "representation": "prob",
                  **record.get("env_kwargs", {})}
    for key in ("rows", "cols", "scenario", "representation"):
        if getattr(args, key) is not None:
            env_kwargs[key] = getattr(args, key)
    env_kwargs["max_steps"] = args.max_steps
    try:
        LeakDetectionEnv(**env_kwargs)  # a bad grid or scenario is an error now, not after training
    except ValueError as err:
        parser.error(str(err))
    timesteps = args.timesteps
    if timesteps is None:
        timesteps = record.get("total_timesteps", record.get("timesteps", 100_000))
    seeds = [TEST_BANK_START + j for j in range(args.test_episodes)]
    baseline = evaluate(ReportAtOnce(), env_kwargs, seeds)
    print(f"{config.algo} {env_kwargs} seed {args.seed}, {timesteps:,} steps; config {config.to_dict()}")
    print(summary_line("report at once", summarise(baseline)))

    from baselines.sb3_agents import train_and_evaluate  # torch and SB3: seconds, so after the checks

    start = time.perf_counter()
    rows = list(train_and_evaluate(config, env_kwargs, seeds, args.seed, timesteps, args.eval_every,
                                   log_dir=args.log_dir))
    wall = time.perf_counter() - start
    blocks = sorted({(r["block"], r["deterministic"]) for r in rows if r["kind"] == "test"})
    last = None
    for block, det in blocks:
        tests = [r for r in rows if r["kind"] == "test" and r["block"] == block and r["deterministic"] is det]
        head = tests[0]
        label = (f"block {block:>2} {'greedy' if det else 'sampled'} eps {head['learning_episodes']:>7,} "
                 f"steps {head['learning_steps']:>8,} train {head['train_wall_s']:6.0f} s")
        last = {"block": block, "deterministic": det, "learning_episodes": head["learning_episodes"],
                "learning_steps": head["learning_steps"], "train_wall_s": head["train_wall_s"],
                **summarise(tests, baseline)}
        print(summary_line(label, last))
        if block == blocks[-1][0] and args.json:
            print(json.dumps({"algo": config.algo, "env_kwargs": env_kwargs, "seed": args.seed,
                              "timesteps": timesteps, "wall_s": wall, **last}))
    print(f"wall {wall:.0f} s (tests included)")


def summary_line(label: str, s: dict[str, Any]) -> str:
    """One printed line of a `summarise` result."""
    line = f"{label}: {_fmt('return', s['return'])} {_fmt('correct', s['correct'], 3)} abort {s['abort']:.3f}"
    line += f" len {s['length']:.1f}"
    if "paired_diff" in s:
        line += f" {_fmt('vs report-at-once', s['paired_diff'])}"
    return line


if __name__ == "__main__":
    main()
