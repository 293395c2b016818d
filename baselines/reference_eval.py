"""``python -m baselines.reference_eval``: measure, tune and bound the reference policies.

Examples::

    python -m baselines.reference_eval measure --rows 5 --cols 5 --bank 1000
    python -m baselines.reference_eval tune --shapes 3x3 5x5 --bank 1000 --policies seek
    python -m baselines.reference_eval ceiling --rows 10 --cols 10 --samples 100000

``measure`` plays every policy on the test bank (seeds ``TEST_BANK_START + j``), prints mean return and
correct-report rate with 95% bootstrap intervals next to the information ceiling, and the
paired bootstrap interval of the best policy's lead over the next. ``tune`` grid-searches a
policy's parameters on the tuning bank (seeds ``TUNING_BANK_START + i``, disjoint from the
test bank and from `thesis_agents`' bank at ``10**6``) and prints the table.

Tuning record (``tune --bank 1000 --max-steps 1000 --shapes 3x3 5x5``, corr_corr, 3x3 and 5x5
tuned jointly, mean return on the tuning bank 3x3 / 5x5; the defaults of the config dataclasses
in `baselines.reference` and `baselines.reference_infotaxis` are these choices)::

    wait       senses=10                  -683.0 / -829.0   (senses=20: -674.0 / -839.0, a tie)
    seek       threshold=0.6 patience=6   -619.8 / -780.7   (thresholds 0.4-1.0 within a point;
                                                             patience 8 and 4: mean -702.5 and
                                                             -704.7 against -700.2, ties)
    centre     threshold=0.4 budget=12    -657.1 / -838.0   (budget=8: -663.5 / -833.0)
    infotaxis  horizon=3 step_cost=env    -624.3 / -762.0   (horizon 4: -623.4 / -761.2, a tie at
               (1/1000)                                      14 belief evaluations per cell instead
                                                             of 9; horizon 1: -655.1 / -796.5;
                                                             cost 1/2000: -613.3 / -773.8, tied;
                                                             1/4000 worse)
"""

from __future__ import annotations

import argparse
import itertools
import json
import shlex
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.ceiling import ceiling_estimate, ceiling_return, exact_information_ceiling, information_ceiling
from baselines.reference_stats import (
    POLICY_NAMES,
    TUNABLE,
    TUNED_REFERENCES,
    env_params,
    make_policy,
    paired_difference,
    policy_config,
    summarise,
    tuned_reference_file,
)
from leak_env.cli_help import HelpFormatter
from leak_env.evaluation import TEST_BANK_START, TUNING_BANK_START, evaluate_many
from leak_env.files import atomic_write, write_marked
from leak_env.model import LATENT_READINGS, SCENARIOS

TUNING_GRIDS: dict[str, dict[str, tuple[Any, ...]]] = {
    "wait": {"senses": (0, 5, 10, 20, 40, 80, 160)},
    "seek": {"threshold": (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0), "patience": (1, 2, 3, 4, 6, 8, 12, 16)},
    "centre": {"threshold": (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0), "budget": (0, 1, 2, 3, 5, 8, 12, 20)},
    "infotaxis": {"horizon": (1, 2, 3, 4), "step_cost": (1e-3, 5e-4, 2.5e-4)},
}
"""The grid searched by ``tune`` for each tunable policy."""


_COMMANDS = {"measure": "play every policy on the test bank", "tune": "grid-search policy parameters",
             "tune-files": "tune per setting and write baselines/configs/references/",
             "tuned-table": "measure the tuned files on the test bank; write the table of their README",
             "ceiling": "the information ceiling"}


SETTING_GRIDS: dict[str, dict[str, tuple[Any, ...]]] = {
    "wait": {"senses": (0, 2, 5, 10, 20, 40, 80, 160)},
    "seek": {"threshold": (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.97, 0.99, 1.0),
             "patience": (1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48)},
    "centre": {"threshold": (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.97, 0.99, 1.0),
               "budget": (0, 1, 2, 3, 5, 8, 12, 20, 32, 48)},
    "infotaxis": {"horizon": (1, 2, 3), "step_cost": (2e-3, 1e-3, 5e-4, 2.5e-4)},
}
"""The grid ``tune-files`` searches per setting: wider than `TUNING_GRIDS`, whose joint 3x3 + 5x5
search under reading A chose the untuned defaults, so that it holds the policies that win under
reading B (a threshold near 0.97 with a sense budget near 24 at the argmax cell, SPEC.md section 7)."""
TUNING_OBJECTIVE = "mean_expected_return"
"""What ``tune-files`` ranks grid points by: the mean expected return given the readings (the
return's expectation, with less variance: `leak_env.evaluation.report_adjustment`)."""


def env_kwargs_of(rows: int, cols: int, scenario: str = "corr_corr", max_steps: int = 1000,
                  latents: str = "episode") -> dict[str, Any]:
    """`LeakDetectionEnv` keyword arguments of a reference-policy evaluation."""
    return {"rows": rows, "cols": cols, "scenario": scenario, "representation": "belief_state",
            "max_steps": max_steps, "latents": latents}


def ceiling(rows: int, cols: int, scenario: str = "corr_corr", samples: int = 200_000,
            seed: int = 0) -> dict[str, float]:
    """The information ceiling (`baselines.ceiling.ceiling_estimate`: exact up to 9 cells, else Monte Carlo)."""
    acc, low, high = ceiling_estimate(rows, cols, samples, seed, scenario)
    return {"correct": acc, "correct_ci_low": low, "correct_ci_high": high,
            "return_bound": ceiling_return(acc)}


def measure(
    rows: int,
    cols: int,
    seeds: Sequence[int],
    scenario: str = "corr_corr",
    max_steps: int = 1000,
    policies: Sequence[str] = POLICY_NAMES,
) -> dict[str, list[dict[str, Any]]]:
    """Evaluation rows of every named policy (tuned defaults) on one bank, by policy name."""
    kwargs = env_kwargs_of(rows, cols, scenario, max_steps)
    params = env_params(kwargs)
    predictors = [make_policy(name, rows, cols, params) for name in policies]
    return dict(zip(policies, evaluate_many(predictors, kwargs, seeds), strict=True))


def compare(results: Mapping[str, list[dict[str, Any]]], seed: int = 0) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Summaries sorted by mean return, and the paired comparison of the best with the next."""
    rng = np.random.default_rng(seed)
    table = sorted(({"policy": name, **summarise(rows, rng)} for name, rows in results.items()),
                   key=lambda s: -s["mean_return"])
    lead: dict[str, Any] = {}
    if len(table) >= 2:
        best, nxt = table[0]["policy"], table[1]["policy"]
        lead = {"best": best, "next": nxt, **paired_difference(results[best], results[nxt], rng)}
    return table, lead


def tune(
    policy: str,
    rows: int,
    cols: int,
    seeds: Sequence[int],
    scenario: str = "corr_corr",
    max_steps: int = 1000,
    grid: Mapping[str, Sequence[Any]] | None = None,
    latents: str = "episode",
    objective: str = "mean_return",
) -> list[dict[str, Any]]:
    """Grid search of one policy's parameters on a bank: one summary per grid point, best first by ``objective``."""
    grid = TUNING_GRIDS[policy] if grid is None else grid
    names = list(grid)
    points = [dict(zip(names, values, strict=True)) for values in itertools.product(*(grid[n] for n in names))]
    kwargs = env_kwargs_of(rows, cols, scenario, max_steps, latents)
    params = env_params(kwargs)
    predictors = [make_policy(policy, rows, cols, params, **point) for point in points]
    rng = np.random.default_rng(0)
    table = [{**point, **summarise(r, rng)} for point, r in zip(points, evaluate_many(predictors, kwargs, seeds),
                                                               strict=True)]
    return sorted(table, key=lambda s: -s[objective])


def tune_file(
    policy: str, rows: int, cols: int, scenario: str, latents: str, bank: int, max_steps: int = 1000,
    command: str = "", out: Path = TUNED_REFERENCES,
) -> Path:
    """Tune ``policy`` on one setting over `SETTING_GRIDS` and write its `tuned_reference_file`.

    The file holds the chosen ``config``, the ``setting``, the tuning bank, the objective, the
    command that wrote it, the untuned default's summary and the ten best grid points'.
    """
    seeds = list(range(TUNING_BANK_START, TUNING_BANK_START + bank))
    start = time.perf_counter()
    table = tune(policy, rows, cols, seeds, scenario, max_steps, SETTING_GRIDS[policy], latents, TUNING_OBJECTIVE)
    kwargs = env_kwargs_of(rows, cols, scenario, max_steps, latents)
    (default_rows,) = evaluate_many([make_policy(policy, rows, cols, env_params(kwargs))], kwargs, seeds)
    names = list(SETTING_GRIDS[policy])
    record = {
        "policy": policy,
        "config": {n: table[0][n] for n in names},
        "setting": {"rows": rows, "cols": cols, "scenario": scenario, "latents": latents, "max_steps": max_steps},
        "bank": {"start": TUNING_BANK_START, "episodes": bank},
        "objective": TUNING_OBJECTIVE,
        "grid": {n: list(v) for n, v in SETTING_GRIDS[policy].items()},
        "command": command,
        "seconds": round(time.perf_counter() - start, 1),
        "default": {"config": policy_config(make_policy(policy, rows, cols)),
                    **summarise(default_rows, np.random.default_rng(0))},
        "top": table[:10],
    }
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / tuned_reference_file(policy, rows, cols, scenario, latents).name
    atomic_write(path, json.dumps(record, indent=1, sort_keys=True) + "\n")
    return path


def _fmt_row(s: Mapping[str, Any]) -> str:
    return (f"{s['mean_return']:8.1f} [{s['return_ci_low']:7.1f}, {s['return_ci_high']:7.1f}]  "
            f"{s['correct']:6.1%} [{s['correct_ci_low']:6.1%}, {s['correct_ci_high']:6.1%}]  "
            f"abort {s['abort']:5.1%}  length {s['length']:6.1f}  sense {s['sense']:5.1f}")


def _cmd_measure(args: argparse.Namespace) -> None:
    seeds = list(range(args.bank_start, args.bank_start + args.bank))
    start = time.perf_counter()
    results = measure(args.rows, args.cols, seeds, args.scenario, args.max_steps, args.policies)
    table, lead = compare(results)
    bound = ceiling(args.rows, args.cols, args.scenario, args.samples)
    print(f"{args.rows}x{args.cols} {args.scenario}, max_steps={args.max_steps}, bank seeds "
          f"{seeds[0]}..{seeds[-1]} ({len(seeds)} episodes), {time.perf_counter() - start:.1f} s")
    print(f"{'policy':<15}{'mean return [95% CI]':>27}  {'correct [95% CI]':>24}")
    for s in table:
        print(f"{s['policy']:<15}{_fmt_row(s)}")
    print(f"{'ceiling':<15}{bound['return_bound']:8.1f} (bound)            {bound['correct']:6.1%} "
          f"[{bound['correct_ci_low']:6.1%}, {bound['correct_ci_high']:6.1%}]")
    if lead:
        verdict = "significant" if lead["ci_low"] > 0 else "not significant"
        print(f"best: {lead['best']}, ahead of {lead['next']} by {lead['difference']:.1f} per episode "
              f"[paired 95% bootstrap CI {lead['ci_low']:.1f}, {lead['ci_high']:.1f}; one-sided paired "
              f"t-test p={lead['p_greater']:.2g}]: {verdict}")


def tune_jointly(
    policy: str,
    shapes: Sequence[tuple[int, int]],
    seeds: Sequence[int],
    scenario: str = "corr_corr",
    max_steps: int = 1000,
) -> list[dict[str, Any]]:
    """`tune` on several grids; grid points ranked by the mean over grids of their mean return."""
    names = list(TUNING_GRIDS[policy])
    joint: dict[tuple[Any, ...], dict[str, Any]] = {}
    for rows, cols in shapes:
        for s in tune(policy, rows, cols, seeds, scenario, max_steps):
            key = tuple(s[n] for n in names)
            entry = joint.setdefault(key, {n: s[n] for n in names})
            entry[f"{rows}x{cols}"] = s
    for entry in joint.values():
        entry["mean_over_grids"] = float(np.mean([entry[f"{r}x{c}"]["mean_return"] for r, c in shapes]))
    return sorted(joint.values(), key=lambda e: -e["mean_over_grids"])


def _cmd_tune(args: argparse.Namespace) -> None:
    seeds = list(range(TUNING_BANK_START, TUNING_BANK_START + args.bank))
    shapes = [_shape(shape) for shape in args.shapes]
    for policy in args.policies:
        if policy not in TUNING_GRIDS:
            print(f"{policy}: nothing to tune")
            continue
        start = time.perf_counter()
        table = tune_jointly(policy, shapes, seeds, args.scenario, args.max_steps)
        names = list(TUNING_GRIDS[policy])
        print(f"tune {policy} on {' '.join(args.shapes)} {args.scenario}, tuning seeds {seeds[0]}.."
              f"{seeds[-1]}, {time.perf_counter() - start:.1f} s; ranked by the mean over grids")
        for entry in table[: args.top]:
            print("  " + "  ".join(f"{n}={entry[n]!s:<7}" for n in names) + f" mean {entry['mean_over_grids']:7.1f}")
            for shape in args.shapes:
                print(f"    {shape:>5} " + _fmt_row(entry[shape]))


TABLE_NAME = "tuned_references"
"""The name of the marker lines (`leak_env.files.MARKER`) of the configs' README that ``tuned-table`` writes between."""


def tuned_rows(path: Path, episodes: int = 1000) -> dict[str, Any]:
    """One tuned file measured on the test bank: tuned and untuned policy, paired, by expected return."""
    record = json.loads(Path(path).read_text())
    setting, policy = record["setting"], record["policy"]
    rows, cols = setting["rows"], setting["cols"]
    kwargs = env_kwargs_of(rows, cols, setting["scenario"], setting["max_steps"], setting["latents"])
    params = env_params(kwargs)
    seeds = range(TEST_BANK_START, TEST_BANK_START + episodes)
    tuned, untuned = evaluate_many([make_policy(policy, rows, cols, params, **record["config"]),
                                    make_policy(policy, rows, cols, params)], kwargs, seeds)
    rng = np.random.default_rng(0)
    return {"record": record, "tuned": summarise(tuned, rng), "untuned": summarise(untuned, rng),
            "lead": paired_difference(tuned, untuned, rng, "expected_return")}


def tuned_table(folder: Path = TUNED_REFERENCES, episodes: int = 1000) -> str:
    """The markdown table of every tuned file in ``folder``, measured on the first ``episodes`` of the test bank."""
    lines = [f"Test bank: the first {episodes:,} episodes (seeds from {TEST_BANK_START:,}); mean expected return "
             "given the readings, and the tuned policy's paired lead over its untuned defaults with its 95% "
             "bootstrap interval. Written by `python -m baselines.reference_eval tuned-table`.", "",
             "| policy | grid | scenario | reading | tuned values | tuning bank | test bank, tuned | untuned | "
             "paired lead [95% CI] | correct, tuned | length, tuned |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    reading = {"episode": "A", "step": "B"}
    for path in sorted(Path(folder).glob("*.json")):
        m = tuned_rows(path, episodes)
        record, tuned, lead = m["record"], m["tuned"], m["lead"]
        s = record["setting"]
        values = " ".join(f"{k}={v:g}" for k, v in sorted(record["config"].items()))
        lines.append(
            f"| {record['policy']} | {s['rows']}x{s['cols']} | {s['scenario']} | {reading[s['latents']]} | {values} | "
            f"{record['top'][0][TUNING_OBJECTIVE]:.1f} | {tuned['mean_expected_return']:.1f} | "
            f"{m['untuned']['mean_expected_return']:.1f} | {lead['difference']:+.1f} [{lead['ci_low']:+.1f}, "
            f"{lead['ci_high']:+.1f}] | {tuned['correct']:.1%} | {tuned['length']:.1f} |")
    return "\n".join(lines) + "\n"


def _cmd_tuned_table(args: argparse.Namespace) -> None:
    text = tuned_table(args.folder, args.bank)
    write_marked(args.folder / "README.md", {TABLE_NAME: lambda: text})
    print(text, end="")


def _cmd_tune_files(args: argparse.Namespace) -> None:
    shapes = [_shape(shape) for shape in args.shapes]
    command = "python -m baselines.reference_eval " + " ".join(map(shlex.quote, args.argv))
    for policy in args.policies:
        for rows, cols in shapes:
            for scenario in args.scenarios:
                for latents in args.latents:
                    path = tune_file(policy, rows, cols, scenario, latents, args.bank, args.max_steps, command,
                                     args.out)
                    record = json.loads(path.read_text())
                    best, default = record["top"][0], record["default"]
                    print(f"{path.name}: {record['config']} {best[TUNING_OBJECTIVE]:.1f} (untuned "
                          f"{default[TUNING_OBJECTIVE]:.1f}), {record['seconds']:.0f} s", flush=True)


def _shape(text: str) -> tuple[int, int]:
    try:
        rows, cols = (int(v) for v in text.split("x"))
    except ValueError:
        raise ValueError(f"--shapes takes grids as RxC (e.g. 3x3); got {text!r}") from None
    return rows, cols


def _cmd_ceiling(args: argparse.Namespace) -> None:
    acc, low, high = information_ceiling(args.rows, args.cols, args.samples, args.seed, args.scenario)
    line = f"{args.rows}x{args.cols} {args.scenario}: Monte Carlo {acc:.2%} [{low:.2%}, {high:.2%}]"
    if args.rows * args.cols <= 9:
        line += f", exact {exact_information_ceiling(args.rows, args.cols, args.scenario):.4%}"
    print(line + f"; return bound {ceiling_return(acc):.1f}")


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line."""
    parser = argparse.ArgumentParser(prog="python -m baselines.reference_eval", description=__doc__,
                                     formatter_class=HelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    files = sub.add_parser("tune-files", formatter_class=HelpFormatter, help=_COMMANDS["tune-files"])
    files.add_argument("--policies", nargs="+", choices=TUNABLE, default=list(TUNABLE), help="policies to tune")
    files.add_argument("--shapes", nargs="+", default=["3x3", "5x5", "10x10"], help="grids, RxC, each tuned alone")
    files.add_argument("--scenarios", nargs="+", choices=SCENARIOS, default=list(SCENARIOS), help="sensor models")
    files.add_argument("--latents", nargs="+", choices=LATENT_READINGS, default=list(LATENT_READINGS),
                       help="readings of Mother Nature (episode: A, step: B)")
    files.add_argument("--bank", type=int, default=1000, help="episodes of the tuning bank")
    files.add_argument("--max-steps", type=int, default=1000, help="abort budget of an episode")
    files.add_argument("--out", type=Path, default=TUNED_REFERENCES, help="folder of the tuned files")
    table = sub.add_parser("tuned-table", formatter_class=HelpFormatter, help=_COMMANDS["tuned-table"])
    table.add_argument("--folder", type=Path, default=TUNED_REFERENCES, help="folder of the tuned files and README")
    table.add_argument("--bank", type=int, default=1000, help="episodes of the test bank")
    for name in ("measure", "tune", "ceiling"):
        p = sub.add_parser(name, formatter_class=HelpFormatter, help=_COMMANDS[name])
        p.add_argument("--rows", type=int, default=3, help="grid rows")
        p.add_argument("--cols", type=int, default=3, help="grid columns")
        p.add_argument("--scenario", default="corr_corr", help="sensor model")
        p.add_argument("--samples", type=int, default=200_000, help="Monte Carlo worlds of the ceiling")
        if name == "ceiling":
            p.add_argument("--seed", type=int, default=0, help="seed of the Monte Carlo worlds")
            continue
        p.add_argument("--max-steps", type=int, default=1000, help="abort budget of an episode")
        p.add_argument("--bank", type=int, default=500, help="episodes")
        p.add_argument("--policies", nargs="+", choices=POLICY_NAMES, default=list(POLICY_NAMES),
                       help="policies to play")
        if name == "measure":
            p.add_argument("--bank-start", type=int, default=TEST_BANK_START, help="seed of the bank's first episode")
        else:
            p.add_argument("--shapes", nargs="+", default=["3x3", "5x5"], help="grids tuned jointly, RxC")
            p.add_argument("--top", type=int, default=10, help="grid points printed, best first")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; returns the exit status."""
    args = parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    try:
        {"measure": _cmd_measure, "tune": _cmd_tune, "tune-files": _cmd_tune_files, "tuned-table": _cmd_tuned_table,
         "ceiling": _cmd_ceiling}[args.command](args)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
