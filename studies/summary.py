"""Summaries of a study's ``tests.csv``: per-setting intervals, normalised scores, pairings.

Writes, next to it:

- ``curves.csv``: per run and test block, the learning curves;
- ``summary.csv``: per agent x setting, last test block: mean return, chance of a correct
  report, abort rate, mean length and normalised score, each with a 95% bootstrap interval
  over runs (over test episodes where a setting has a single run, or identical runs);
- ``paired.csv``: differences between agents on the shared bank;
- ``aggregate.csv``: IQM of normalised scores across settings with stratified-bootstrap
  intervals, and probabilities of improvement.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd

from studies import stats
from studies.harness import atomic_write

SETTING = ["rows", "cols", "scenario"]
AGENT = ["agent", "representation", "gamma"]
CEILING_SAMPLES = 20_000
CEILING_SEED = 20_240_601


@lru_cache(maxsize=None)
def ceiling_return(rows: int, cols: int) -> float:
    """``-1000 * (1 - accuracy)`` of the information ceiling (Monte Carlo, fixed seed)."""
    from baselines import information_ceiling

    accuracy = information_ceiling(rows, cols, CEILING_SAMPLES, CEILING_SEED)[0]
    return -1000.0 * (1.0 - accuracy)


def report_at_once_return(rows: int, cols: int) -> float:
    """Expected return of reporting at once: a uniform guess among ``rows * cols`` cells."""
    return -1000.0 * (1.0 - 1.0 / (rows * cols))


def load_all_tests(folder: Path) -> pd.DataFrame:
    """Every test-episode row, ready to group.

    ``gamma`` is "na" for reference policies, and ``_sampled`` is appended to the agent of
    test episodes played with sampled (not greedy) actions.
    """
    # low_memory=False: one dtype per column (PPO-family columns are empty for other agents).
    frame = pd.read_csv(folder / "tests.csv", keep_default_na=False, na_values=[""], low_memory=False)
    frame["gamma"] = frame["gamma"].map(lambda g: "na" if pd.isna(g) else f"{float(g):g}")
    if "deterministic" in frame:  # PPO-family rows are tested greedy and sampled: two agents
        sampled = frame["deterministic"].astype(str).str.lower() == "false"
        frame.loc[sampled, "agent"] = frame.loc[sampled, "agent"] + "_sampled"
    return frame


def last_block(frame: pd.DataFrame) -> pd.DataFrame:
    """The last test block of every run."""
    last = frame.groupby(AGENT + SETTING + ["run_seed"])["block"].transform("max")
    return frame[frame["block"] == last].copy()


def curves_table(frame: pd.DataFrame) -> pd.DataFrame:
    """Per run and test block: mean return, correct and abort rates, mean length.

    These are the learning curves, small enough to commit where the per-episode ``tests.csv``
    is not.
    """
    keys = AGENT + SETTING + ["run_seed", "block", "learning_episodes", "learning_steps"]
    return frame.groupby(keys, sort=True).agg(
        mean_return=("return", "mean"),
        correct_rate=("outcome", lambda s: float((s == "correct").mean())),
        abort_rate=("outcome", lambda s: float((s == "abort").mean())),
        mean_length=("length", "mean"),
        mean_sense=("sense", "mean"),
        mean_move=("move", "mean"),
        episodes=("return", "size"),
    ).reset_index()


def per_run(tests: pd.DataFrame) -> pd.DataFrame:
    """One row per run: its mean return, correct rate, abort rate and length, normalised score."""
    grouped = tests.groupby(AGENT + SETTING + ["run_seed"], sort=True)
    runs = grouped.agg(
        mean_return=("return", "mean"),
        correct_rate=("outcome", lambda s: float((s == "correct").mean())),
        abort_rate=("outcome", lambda s: float((s == "abort").mean())),
        mean_length=("length", "mean"),
        episodes=("return", "size"),
    ).reset_index()
    runs["normalised_score"] = [
        float(stats.normalised_score(r.mean_return, report_at_once_return(r.rows, r.cols),
                                     ceiling_return(r.rows, r.cols)))
        for r in runs.itertuples()
    ]
    return runs


def summary_table(tests: pd.DataFrame, runs: pd.DataFrame) -> pd.DataFrame:
    """Per agent x setting: every metric with ``_mean``, ``_ci_low`` and ``_ci_high`` columns."""
    out = []
    episode_metrics = {
        "mean_return": tests["return"], "correct_rate": (tests["outcome"] == "correct").astype(float),
        "abort_rate": (tests["outcome"] == "abort").astype(float), "mean_length": tests["length"],
    }
    for key, group in runs.groupby(AGENT + SETTING, sort=True):
        row = dict(zip(AGENT + SETTING, key, strict=True))
        row["runs"] = len(group)
        # Runs of a deterministic policy are identical: their spread says nothing, use episodes.
        over_runs = len(group) > 1 and group["mean_return"].nunique() > 1
        row["ci_over"] = "runs" if over_runs else "episodes"
        mask = np.ones(len(tests), bool)
        for col, value in zip(AGENT + SETTING, key, strict=True):
            mask &= (tests[col] == value).to_numpy()
        for metric in ("mean_return", "correct_rate", "abort_rate", "mean_length", "normalised_score"):
            if over_runs or metric == "normalised_score":
                values = group[metric].to_numpy()
            else:
                values = episode_metrics[metric][mask].to_numpy()
            interval = stats.bootstrap_mean(values)
            row[f"{metric}_mean"], row[f"{metric}_ci_low"], row[f"{metric}_ci_high"] = interval
        out.append(row)
    return pd.DataFrame(out)


def paired_table(tests: pd.DataFrame) -> pd.DataFrame:
    """Per setting and pair of agents: mean paired difference of return on the shared bank."""
    out = []
    for key, group in tests.groupby(SETTING, sort=True):
        by_agent = group.groupby(AGENT + ["episode_seed"])["return"].mean().unstack(AGENT)
        by_agent = by_agent.dropna(axis=0)
        for a, b in combinations(sorted(by_agent.columns, key=str), 2):
            diff = stats.paired_difference(by_agent[a].to_numpy(), by_agent[b].to_numpy())
            out.append({
                **dict(zip(SETTING, key, strict=True)),
                "agent_a": "/".join(map(str, a)), "agent_b": "/".join(map(str, b)),
                "episodes": len(by_agent), "diff_mean": diff.mean, "diff_ci_low": diff.ci_low,
                "diff_ci_high": diff.ci_high,
                "significant": bool(diff.ci_low > 0 or diff.ci_high < 0),
            })
    return pd.DataFrame(out)


def aggregate_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Per agent: IQM of normalised scores over settings, and P(improvement) over each other."""
    runs = runs.assign(task=runs[SETTING].astype(str).agg("-".join, axis=1))
    runs = runs.assign(label=runs[AGENT].astype(str).agg("/".join, axis=1))
    matrices = {}
    for label, group in runs.groupby("label", sort=True):
        table = group.pivot_table(index="run_seed", columns="task", values="normalised_score")
        matrices[label] = table
    out = []
    tasks = sorted(set(runs["task"]))
    for label, table in matrices.items():
        if list(table.columns) != tasks or table.isna().any().any():
            continue  # IQM across settings only for agents run on every setting, every seed
        interval = stats.stratified_bootstrap(table.to_numpy())
        row = {"agent": label, "tasks": len(tasks), "runs": len(table), "iqm_mean": interval.mean,
               "iqm_ci_low": interval.ci_low, "iqm_ci_high": interval.ci_high}
        for other, other_table in matrices.items():
            if other != label and list(other_table.columns) == tasks and not other_table.isna().any().any():
                row[f"p_improve_over[{other}]"] = stats.probability_of_improvement(
                    table.to_numpy(), other_table.to_numpy())
        out.append(row)
    return pd.DataFrame(out)


def summarise(folder: Path) -> None:
    """Write ``summary.csv``, ``paired.csv`` and ``aggregate.csv`` of a finished study."""
    every = load_all_tests(folder)
    tests = last_block(every)
    runs = per_run(tests)
    for name, table in (("summary", summary_table(tests, runs)), ("paired", paired_table(tests)),
                        ("aggregate", aggregate_table(runs)), ("curves", curves_table(every))):
        atomic_write(folder / f"{name}.csv", table.to_csv(index=False, float_format="%.6g"))


def combine(folders: Sequence[Path], out: Path) -> None:
    """Write one ranking across the parts of a preset (e.g. the grids of ``compare``) into ``out``.

    ``summary.csv`` stacks the parts' summaries; ``aggregate.csv`` is `aggregate_table` over
    every setting of every part, an agent counted as one whatever representation each part
    gave it (``representation`` reads "per part" where a part ran the agent on one only).
    """
    out.mkdir(parents=True, exist_ok=True)
    parts = []
    for folder in folders:
        runs = per_run(last_block(load_all_tests(Path(folder))))
        single = runs.groupby("agent")["representation"].transform("nunique") == 1
        parts.append(runs.assign(representation=runs["representation"].where(~single, "per part")))
    runs = pd.concat(parts, ignore_index=True)
    summary = pd.concat([pd.read_csv(Path(f) / "summary.csv") for f in folders], ignore_index=True)
    for name, table in (("summary", summary), ("aggregate", aggregate_table(runs))):
        atomic_write(out / f"{name}.csv", table.to_csv(index=False, float_format="%.6g"))
