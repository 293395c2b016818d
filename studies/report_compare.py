"""The tables of results/README.md's comparison studies under reading A (`compare`, `compare_<variant>`).

Every table reads a study's parts (`report_format.parts`: ``<study>_<rows>x<cols>``, found by
glob) or its combined folder: the final bank's summary, ``paired.csv``'s pairs (Holm-adjusted
within each part), the test blocks of ``curves.csv`` (plateaus: `stats.block_difference` over the
runs) and ``aggregate.csv``'s ranking.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from studies import stats
from studies.report_format import (
    block_change,
    episode_cell,
    final_runs,
    grid,
    is_reference,
    learner_runs,
    pair,
    paired_cell,
    parts,
    signed,
    table,
)

BEST_REFERENCE = "best reference"
"""In `pairs`: the reference policy of the highest mean return in the setting."""


def _settings(results: Path, study: str) -> list[tuple[Path, str, pd.DataFrame]]:
    """(part folder, scenario, its summary rows) of every setting of ``study``, smallest grid first."""
    out = []
    for folder in parts(results, study):
        summary = pd.read_csv(folder / "summary.csv")
        out += [(folder, scenario, rows) for scenario, rows in summary.groupby("scenario", sort=True)]
    return out


def _best(rows: pd.DataFrame, references: bool) -> pd.Series:
    """The reference policy (or learner) of the highest mean return among ``rows``."""
    mine = rows[rows["agent"].map(is_reference) == references]
    return mine.sort_values("mean_return_mean", ascending=False).iloc[0]


def _agent(rows: pd.DataFrame, agent: str) -> pd.Series:
    return rows[rows["agent"] == agent].iloc[0]


def final_bank(results: Path, study: str, others: Sequence[tuple[str, str]] = ()) -> str:
    """Per scenario: every agent of ``study`` on the final bank, a column per grid, best first.

    ``others``: (study, agent) rows of other studies on the same grids and scenario, for comparison.
    """
    out = []
    settings = _settings(results, study)
    for scenario in sorted({s for _, s, _ in settings}):
        columns = [(folder, rows) for folder, s, rows in settings if s == scenario]
        cells: dict[str, dict[str, pd.Series]] = {}
        for folder, rows in columns:
            for _, r in rows.iterrows():
                cells.setdefault(r["agent"], {})[folder.name] = r
            for other, agent in others:
                theirs = results / f"{other}_{grid(rows.iloc[0])}" / "summary.csv"
                if theirs.exists():
                    found = pd.read_csv(theirs).query("agent == @agent and scenario == @scenario")
                    if len(found):
                        cells.setdefault(f"{agent} (`{other}`)", {})[folder.name] = found.iloc[0]
        order = sorted(cells, key=lambda a: -np.mean([r["mean_return_mean"] for r in cells[a].values()]))
        header = ["agent"] + [f"{grid(rows.iloc[0])} {scenario}" for _, rows in columns]
        body = [[a] + [episode_cell(cells[a][f.name]) if f.name in cells[a] else "" for f, _ in columns]
                for a in order]
        out.append(table(header, body))
    return "\n".join(out)


def versus_best(results: Path, study: str, learners: Sequence[str] = (), earlier: int = 7, later: int = 10) -> str:
    """Per setting: the best learner (of ``learners``, default all) against the best reference, and its plateau.

    The pair is ``paired.csv``'s (final bank, Holm over the part's pairs); the plateau is
    `stats.block_difference` of its test blocks ``later - earlier`` over the runs.
    """
    body = []
    for folder, scenario, rows in _settings(results, study):
        candidates = rows[rows["agent"].isin(learners)] if learners else rows
        learner, reference = _best(candidates, references=False), _best(rows, references=True)
        difference = pair(pd.read_csv(folder / "paired.csv"), scenario, learner, reference)
        change, verdict = block_change(pd.read_csv(folder / "curves.csv"), learner, earlier, later)
        body.append([f"{grid(learner)} {scenario}", f"{reference['agent']} {reference['mean_return_mean']:.0f}",
                     f"{learner['agent']} {learner['mean_return_mean']:.0f}", paired_cell(difference),
                     f"{signed(*change)}, {verdict}"])
    return table(["setting", "best reference", "best learner", "learner - reference [95% CI], Holm p",
                  f"blocks {later} - {earlier} [95% CI over runs], verdict"], body)


def plateaus(results: Path, study: str, earlier: int = 7, later: int = 10) -> str:
    """Every learner of ``study``: its mean test return at blocks ``earlier`` and ``later``, the change, the verdict."""
    body = []
    for folder, scenario, rows in _settings(results, study):
        curves = pd.read_csv(folder / "curves.csv")
        for _, learner in rows[~rows["agent"].map(is_reference)].iterrows():
            change, verdict = block_change(curves, learner, earlier, later)
            at = learner_runs(curves, learner).mean()
            body.append([learner["agent"], f"{grid(learner)} {scenario}", f"{at[earlier]:.0f} / {at[later]:.0f}",
                         signed(*change), verdict])
    return table(["learner", "setting", f"test return at block {earlier} / {later}",
                  f"change, blocks {earlier} -> {later} [95% CI over runs]", "verdict"], body)


def pairs(results: Path, study: str, wanted: Sequence[tuple[str, str]]) -> str:
    """Per setting: the pairs ``a - b`` of ``wanted`` on the final bank (`BEST_REFERENCE` may name ``b``)."""
    body = []
    for folder, scenario, rows in _settings(results, study):
        paired, reference = pd.read_csv(folder / "paired.csv"), _best(rows, references=True)
        cells = [paired_cell(pair(paired, scenario, _agent(rows, a),
                                  reference if b == BEST_REFERENCE else _agent(rows, b))) for a, b in wanted]
        body.append([f"{grid(reference)} {scenario}", f"{reference['agent']} {reference['mean_return_mean']:.0f}"]
                    + cells)
    return table(["setting", BEST_REFERENCE] + [f"{a} - {b} [95% CI]" for a, b in wanted], body)


def clone_blocks(results: Path, study: str, learners: Sequence[str]) -> str:
    """What learning does to a warm-started clone: block 0 (the clone), the last block, and two changes."""
    body = []
    for folder, scenario, rows in _settings(results, study):
        curves = pd.read_csv(folder / "curves.csv")
        seek = learner_runs(curves, _agent(rows, "seek"))[0].mean()
        for agent in learners:
            learner = _agent(rows, agent)
            at = learner_runs(curves, learner).mean()
            last = int(at.index.max())
            whole, whole_verdict = block_change(curves, learner, 0, last)
            end, end_verdict = block_change(curves, learner, last - 3, last)
            body.append([f"{grid(learner)} {scenario}", agent, f"{seek:.0f}", f"{at[0]:.0f}", f"{at[last]:.0f}",
                         f"{signed(*whole)}, {whole_verdict}", f"{signed(*end)}, {end_verdict}"])
    return table(["setting", "agent", "seek (block bank)", "block 0 (the clone)", "last block",
                  "last - 0 [95% CI over runs]", "last 3 blocks [95% CI over runs]"], body)


def versus_part(results: Path, study: str, base: str = "compare", same: Mapping[str, str] | None = None,
                metric: str = "mean_return") -> str:
    """Each learner of ``study`` against the same agent of ``base`` on the same setting and bank.

    `stats.difference_of_means` of the runs' final-bank means (the runs of the two parts are
    independent: a bootstrap over the runs of each). ``same`` maps a learner of ``study`` to its
    counterpart's name in ``base`` where they differ (``ppo_scale`` -> ``ppo``). ``metric``: the
    curves' column compared (`studies.summary.EXPECTED` under reading B).
    """
    same = same or {}
    body = []
    for folder, scenario, rows in _settings(results, study):
        theirs = results / f"{base}_{folder.name.rsplit('_', 1)[1]}"
        base_curves = pd.read_csv(theirs / "curves.csv")
        base_summary = pd.read_csv(theirs / "summary.csv").query("scenario == @scenario")
        curves = pd.read_csv(folder / "curves.csv")
        for _, learner in rows[~rows["agent"].map(is_reference)].iterrows():
            counterpart = same.get(learner["agent"], learner["agent"])
            if counterpart not in set(base_summary["agent"]):
                continue
            other = _agent(base_summary, counterpart)
            difference = stats.difference_of_means(final_runs(curves, learner, metric),
                                                   final_runs(base_curves, other, metric))
            body.append([f"{grid(learner)} {scenario}", learner["agent"] if counterpart == learner["agent"]
                         else f"{learner['agent']} / {counterpart}",
                         f"{learner['representation']} {learner[f'{metric}_mean']:.0f}",
                         f"{other['representation']} {other[f'{metric}_mean']:.0f}", signed(*difference)])
    measured = "" if metric == "mean_return" else f"{metric.removeprefix('mean_').replace('_', ' ')} "
    return table(["setting", "learner", f"`{study}`", f"`{base}`",
                  f"{measured}difference [95% CI over the runs of both]"], body)


def ranking(results: Path, folder: str, expected: bool = False) -> str:
    """``aggregate.csv``'s ranking: IQM and mean normalised score, P(improvement) over the next agent.

    ``expected``: of the normalised expected return given the readings (``expected_*`` metrics),
    on which the studies since the expected return exists rank (`studies.summary.EXPECTED`).
    """
    aggregate = pd.read_csv(results / folder / "aggregate.csv")
    prefix = "expected_" if expected else ""
    iqm, mean = f"{prefix}iqm", f"{prefix}mean"
    own = aggregate[aggregate["metric"].isin([iqm, mean])].pivot(index="agent", columns="metric")
    order = own["estimate"].sort_values(iqm, ascending=False).index.tolist()
    improvement = aggregate[aggregate["metric"] == f"{prefix}p_improvement"].set_index(["agent", "other"])
    body = []
    for rank, agent in enumerate(order, start=1):
        scores = [f"{own.loc[agent, ('estimate', m)]:.3f} [{own.loc[agent, ('ci_low', m)]:.3f}, "
                  f"{own.loc[agent, ('ci_high', m)]:.3f}]" for m in (iqm, mean)]
        following = ""
        if rank < len(order):
            p = improvement.loc[(agent, order[rank])]
            following = f"{p['estimate']:.2f} [{p['ci_low']:.2f}, {p['ci_high']:.2f}]"
        name, representation, gamma = agent.split("/")
        if len({a.split("/")[1] for a in order if a.split("/")[0] == name}) > 1:  # one agent, several views
            name = f"{name} `{representation}`"
        body.append([str(rank), name if gamma == "na" else f"{name} (gamma {gamma})", *scores, following])
    score = "normalised expected score" if expected else "normalised score"
    return table(["rank", "agent", f"IQM {score} [95% CI]", "mean [95% CI]",
                  "P(improvement) over the next [95% CI]"], body)


def full_parts(results: Path) -> str:
    """``compare_full_parts``: every agent's mean return on the final bank, a row per setting."""
    summary = pd.read_csv(results / "compare_full_parts" / "summary.csv")
    summary["setting"] = summary["rows"].astype(str) + "x" + summary["cols"].astype(str) + " " + summary["scenario"]
    means = summary.pivot_table(index=["scenario", "rows", "setting"], columns="agent", values="mean_return_mean")
    agents = means.mean().sort_values(ascending=False).index.tolist()
    body = [[setting] + [f"{means.loc[(s, r, setting), a]:.0f}" for a in agents]
            for (s, r, setting) in means.index]
    return table(["setting"] + agents, body)
