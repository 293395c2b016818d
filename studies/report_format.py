"""What every generated table of `studies.report` shares: reading the committed CSVs and formatting cells.

A study's parts are the folders ``<study>_<rows>x<cols>`` (`parts`, found by glob, so a part
added later joins its tables); a cell of a learner is the mean over its runs, of a
deterministic reference policy the mean over the bank's episodes, each with its 95% interval as
``summary.csv`` holds it.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from studies import stats
from studies.summary import FINAL_BANK

READING = {"episode": "A", "step": "B"}
REFERENCE_AGENTS = ("report_at_once", "seek", "seek_tuned", "centre_tuned", "wait_tuned", "infotaxis_tuned",
                    "centre", "wait", "infotaxis", "random")
"""The hand-written policies, as a study names them (untuned and tuned)."""


def parts(results: Path, study: str) -> list[Path]:
    """The folders ``<study>_<rows>x<cols>`` of ``results`` that hold a summary, smallest grid first.

    ``compare_rppo``'s parts are ``compare_rppo_3x3`` ..., not ``compare_rppo_models_3x3``.
    """
    name = re.compile(rf"{re.escape(study)}_(\d+)x(\d+)")
    found = [(int(m.group(1)), f) for f in results.glob(f"{study}_*x*")
             if (m := name.fullmatch(f.name)) and (f / "summary.csv").exists()]
    return [f for _, f in sorted(found)]


def grid(row: pd.Series) -> str:
    """``RxC`` of a row's grid."""
    return f"{row['rows']}x{row['cols']}"


def is_reference(agent: str) -> bool:
    """Whether ``agent`` is a hand-written policy (`REFERENCE_AGENTS`), not a learner."""
    return agent in REFERENCE_AGENTS


def interval(row: pd.Series, metric: str, digits: int = 1) -> str:
    """``mean [low, high]`` of a summary row's ``metric`` (the mean alone without an interval)."""
    mean, low, high = (row[f"{metric}_{part}"] for part in ("mean", "ci_low", "ci_high"))
    if pd.isna(low):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def signed(mean: float, low: float, high: float, digits: int = 1) -> str:
    """``+m [+l, +h]``; the mean alone where the interval is NaN (fewer than `stats.MIN_RUNS` runs)."""
    if np.isnan(low):
        return f"{mean:+.{digits}f} ({stats.TOO_FEW_RUNS})"
    return f"{mean:+.{digits}f} [{low:+.{digits}f}, {high:+.{digits}f}]"


def rate(value: float) -> str:
    """A share as a percentage: one decimal below 10% (0.3% of aborts matters), none above."""
    return f"{value:.1%}" if 0 < value < 0.1 else f"{value:.0%}"


def episode_cell(row: pd.Series) -> str:
    """Mean return [95% CI], correct-report rate, abort rate, mean episode length of a summary row."""
    return (f"{interval(row, 'mean_return', 0)}, {rate(row['correct_rate_mean'])}, {rate(row['abort_rate_mean'])}, "
            f"{row['mean_length_mean']:.1f}")


def label(row: pd.Series) -> str:
    """The agent's label in ``paired.csv`` and ``aggregate.csv``: ``agent/representation/gamma``."""
    gamma = "na" if pd.isna(row["gamma"]) or row["gamma"] == "na" else f"{float(row['gamma']):g}"
    return f"{row['agent']}/{row['representation']}/{gamma}"


def pair(paired: pd.DataFrame, scenario: str, a: pd.Series, b: pd.Series, prefix: str = "") -> dict[str, float]:
    """The pair ``a - b`` from ``paired.csv`` (its rows hold each pair once, in label order).

    ``prefix``: ``"expected_"`` for the expected return's columns, ``""`` for the return's.
    """
    la, lb = label(a), label(b)
    rows = paired[(paired["scenario"] == scenario) & (paired["agent_a"].isin([la, lb]))
                  & (paired["agent_b"].isin([la, lb]))]
    if len(rows) != 1:
        raise ValueError(f"paired.csv holds {len(rows)} rows of {la} and {lb} on {scenario}; expected 1")
    r = rows.iloc[0]
    sign = 1.0 if r["agent_a"] == la else -1.0
    low, high = sorted((sign * r[f"{prefix}diff_ci_low"], sign * r[f"{prefix}diff_ci_high"]))
    return {"mean": sign * r[f"{prefix}diff_mean"], "low": low, "high": high, "p_holm": r[f"{prefix}p_holm"]}


def paired_cell(difference: dict[str, float]) -> str:
    """``+m [+l, +h], Holm p`` of a `pair`."""
    return f"{signed(difference['mean'], difference['low'], difference['high'])}, Holm p {difference['p_holm']:.2g}"


def learner_runs(curves: pd.DataFrame, row: pd.Series, metric: str = "mean_return") -> pd.DataFrame:
    """(run_seed, block) -> ``metric`` of one learner's test blocks (the final bank left out)."""
    mine = curves[(curves["agent"] == row["agent"]) & (curves["representation"] == row["representation"])
                  & (curves["scenario"] == row["scenario"])]
    if "bank" in mine:
        mine = mine[mine["bank"] != FINAL_BANK]
    return mine.pivot_table(index="run_seed", columns="block", values=metric)


def final_runs(curves: pd.DataFrame, row: pd.Series, metric: str = "mean_return") -> np.ndarray:
    """One learner's mean return (or another ``metric`` of curves.csv) on the final bank, a value per run, by seed."""
    mine = curves[(curves["agent"] == row["agent"]) & (curves["representation"] == row["representation"])
                  & (curves["scenario"] == row["scenario"]) & (curves["bank"] == FINAL_BANK)]
    return mine.sort_values("run_seed")[metric].to_numpy()


def block_change(curves: pd.DataFrame, row: pd.Series, earlier: int, later: int,
                 metric: str = "mean_return") -> tuple[stats.Interval, str]:
    """`stats.block_difference` of a learner's blocks ``later - earlier`` and its `stats.plateau_verdict`."""
    by_block = learner_runs(curves, row, metric)
    difference = stats.block_difference(by_block[later].to_numpy(), by_block[earlier].to_numpy())
    return difference, stats.plateau_verdict(difference)


def table(header: list[str], rows: list[list[str]]) -> str:
    """A markdown table, one line per row, ending in a newline."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"
