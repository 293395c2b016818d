"""``python -m studies report [--check]``: the generated tables of every document of `DOCUMENTS`.

The documents: results/README.md, README.md and baselines/configs/README.md.

Each table is a pure function of committed CSVs (`TABLES`; README.md's preset table, of the
presets and their catalogue: `README_TABLES`), written between the marker lines
``<!-- report:NAME -->`` and ``<!-- /report:NAME -->``; the prose around them is left as it
is. ``--check`` writes nothing and exits 1 when a committed file differs from what it would
write (CI runs it), naming the tables that differ. A marker without a
table, or a table without its markers, is an error.

Tables of the studies since the expected return exists (`studies.summary.EXPECTED`) rank on
it, with the realised return beside it. The older sections' tables are not generated yet.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from leak_env.files import render_marked, write_marked
from studies import report_compare as compare
from studies import report_thesis as thesis
from studies import stats
from studies.report_format import (
    READING,
    REFERENCE_AGENTS,
    interval,
    label,
    learner_runs,
    pair,
    parts,
    rate,
    signed,
    table,
)
from studies.summary import EXPECTED, ceiling_bound

RESULTS = Path(__file__).resolve().parent.parent / "results"


def references_tuned(results: Path) -> str:
    """Every reference policy, untuned and tuned per setting, on 1,000 test episodes, by reading, grid and scenario."""
    lines = ["| reading | grid | scenario | policy | expected return [95% CI] | return [95% CI] | correct | "
             "length | ceiling |", "|---|---|---|---|---|---|---|---|---|"]
    for latents in ("episode", "step"):
        folder = results / f"references_tuned_{latents}"
        summary = pd.read_csv(folder / "summary.csv")
        summary = summary.sort_values(["rows", "scenario", f"{EXPECTED}_mean"], ascending=[True, True, False])
        for _, r in summary.iterrows():
            lines.append(
                f"| {READING[latents]} | {r['rows']}x{r['cols']} | {r['scenario']} | {r['agent']} | "
                f"{interval(r, EXPECTED)} | {interval(r, 'mean_return')} | {r['correct_rate_mean']:.1%} | "
                f"{r['mean_length_mean']:.1f} | {ceiling_text(r['rows'], r['cols'], latents)} |")
    return "\n".join(lines) + "\n"


def ceiling_text(rows: int, cols: int, latents: str) -> str:
    """``-206.7 (exact)`` or ``-229.2 [-231.0, -227.5]``: the ceiling's return bound as the tables print it."""
    bound, low, high = ceiling_bound(rows, cols, latents)
    return f"{bound:.1f} (exact)" if low == high else f"{bound:.1f} [{low:.1f}, {high:.1f}]"


def compare_step(results: Path, study: str = "compare_step") -> str:
    """compare_step's parts: the ranking on the final bank, each learner against the best tuned reference.

    ``study``: another study of compare_step's shape (compare_step_tuned, compare_step_expected).
    """
    lines = ["| grid | scenario | agent | expected return [95% CI] | return [95% CI] | correct | abort | length |",
             "|---|---|---|---|---|---|---|---|"]
    versus = ["| grid | scenario | learner | best tuned reference | expected return difference [95% CI] | "
              "Holm p | verdict | plateau (last block - block at half the budget) |",
              "|---|---|---|---|---|---|---|---|"]
    for folder in parts(results, study):
        summary, paired = pd.read_csv(folder / "summary.csv"), pd.read_csv(folder / "paired.csv")
        curves = pd.read_csv(folder / "curves.csv")
        for scenario, part in summary.groupby("scenario", sort=True):
            part = part.sort_values(f"{EXPECTED}_mean", ascending=False)
            for _, r in part.iterrows():
                lines.append(f"| {r['rows']}x{r['cols']} | {scenario} | {r['agent']} | {interval(r, EXPECTED)} | "
                             f"{interval(r, 'mean_return')} | {r['correct_rate_mean']:.1%} | "
                             f"{r['abort_rate_mean']:.1%} | {r['mean_length_mean']:.1f} |")
            tuned = part[part["agent"].str.endswith("_tuned")]
            best = tuned.iloc[0]
            for _, learner in part[~part["agent"].isin(REFERENCE_AGENTS)].iterrows():
                difference = pair(paired, scenario, learner, best, prefix="expected_")
                plateau = _plateau(curves, learner)
                versus.append(f"| {learner['rows']}x{learner['cols']} | {scenario} | {learner['agent']} | "
                              f"{best['agent']} | {signed(*(difference[k] for k in ('mean', 'low', 'high')))} | "
                              f"{difference['p_holm']:.2g} | {_verdict(difference)} | {plateau} |")
    return "\n".join(lines) + "\n\n" + "\n".join(versus) + "\n"


STEP_LEARNER_PARTS = ("compare_step_sb3", "compare_step_rppo", "compare_step_linear", "compare_step_deadline")
"""compare_step_learners' parts of a grid (``<part>_<R>x<C>``), each with the tuned references beside its learners
(``compare_step_rppo`` on 10x10 only, `studies.presets.RPPO_OWN_PART`)."""
STEP_OTHERS = ("compare_step", "compare_step_tuned", "compare_step_expected")
"""Studies whose learners on the same banks `step_learners` lists beside compare_step_learners' own."""
HEADROOM_STUDIES = (*STEP_OTHERS, *STEP_LEARNER_PARTS)
"""The studies under reading B whose learners `headroom` takes the best of, per grid (``<study>_<R>x<C>``)."""


def headroom(results: Path) -> str:
    """Under reading B, per grid and scenario: the ceiling, the best tuned reference, the best learner, what is left.

    The best learner is the one of the highest mean expected return on the final bank among every
    learner of `HEADROOM_STUDIES` committed for that grid (the same banks), its study named.
    """
    refs = pd.read_csv(results / "references_tuned_step" / "summary.csv")
    lines = ["| grid | scenario | information ceiling | best tuned reference (expected return) | best learner "
             "(its study) | ceiling - best reference | ceiling - best learner |", "|---|---|---|---|---|---|---|"]
    for (rows, cols, scenario), part in refs.groupby(["rows", "cols", "scenario"], sort=True):
        ceiling = ceiling_bound(rows, cols, "step")[0]
        best = part[part["agent"].str.endswith("_tuned")].sort_values(f"{EXPECTED}_mean").iloc[-1]
        learners = []
        for study in HEADROOM_STUDIES:
            folder = results / f"{study}_{rows}x{cols}"
            if (folder / "summary.csv").exists():
                summary = pd.read_csv(folder / "summary.csv")
                mine = summary[(summary["scenario"] == scenario) & ~summary["agent"].isin(REFERENCE_AGENTS)]
                learners += [(r[f"{EXPECTED}_mean"], r["agent"], study) for _, r in mine.iterrows()]
        learner, left = "not run", ""
        if learners:
            value, agent, study = max(learners)
            learner, left = f"{agent} (`{study}`) {value:.1f}", f"{ceiling - value:.1f}"
        lines.append(f"| {rows}x{cols} | {scenario} | {ceiling_text(rows, cols, 'step')} "
                     f"| {best['agent']} {best[f'{EXPECTED}_mean']:.1f} | "
                     f"{learner} | {ceiling - best[f'{EXPECTED}_mean']:.1f} | {left} |")
    return "\n".join(lines) + "\n"


def _labelled_curves(folder: Path) -> pd.DataFrame:
    """A folder's ``curves.csv`` with each row's agent `label` (agent, representation, gamma) in ``label``."""
    curves = pd.read_csv(folder / "curves.csv")
    return curves.assign(label=curves.apply(label, axis=1))


def _final_bank(curves: pd.DataFrame, row: pd.Series) -> pd.DataFrame:
    """One agent's final-bank rows of `_labelled_curves` (agent, representation, gamma and scenario matched)."""
    return curves[(curves["bank"] == "final") & (curves["scenario"] == row["scenario"])
                  & (curves["label"] == label(row))]


def _verdict(difference: dict[str, float]) -> str:
    """``above`` / ``below`` / ``within`` the reference by a `pair`'s interval, and whether Holm's p is below 0.05."""
    verdict = "above" if difference["low"] > 0 else "below" if difference["high"] < 0 else "within"
    return verdict + (" (significant)" if difference["p_holm"] < 0.05 else " (not significant)")


def _acting(final: pd.DataFrame) -> float:
    """What moving and sensing cost an agent on the final bank (every move and sense costs 1; a report 0)."""
    return -float((final["mean_sense"] + final["mean_move"]).mean())


def loss_source(acting: float, report: float, abort_rate: float) -> str:
    """Where a learner's expected return differs from a reference's, by its two parts.

    ``acting``: the learner's cost of moving and sensing less the reference's (positive: it
    spends fewer steps); ``report``: the rest of the difference in expected return, the report
    term -1000 * (1 - P(L = declared | readings)) and the abort penalty (positive: surer reports).
    A learner that aborts in at least 0.5% of the episodes is said to, first.
    """
    aborts = f"aborts in {rate(abort_rate)} of episodes; " if abort_rate >= 0.005 else ""
    ahead = acting + report >= 0
    if report < 0 <= acting:
        what = "ahead: its fewer steps outweigh its less sure reports" if ahead else \
            "stops sooner and reports less surely"
    elif report < 0 and acting < 0:
        what = "takes more steps and reports less surely"
    elif acting < 0:
        what = "ahead: its surer reports outweigh its extra steps" if ahead else \
            "reports more surely, but its extra steps cost more"
    else:
        what = "ahead on both: fewer steps and surer reports"
    return aborts + what


def _step_display(row: pd.Series, part: str) -> str:
    """An agent's name in the learner tables: linear Q with its representation, discount and part."""
    if row["agent"] != "linear_q":
        return str(row["agent"])
    deadline = ", 30-step learning deadline" if part.startswith("compare_step_deadline") else ""
    return f"linear_q `{row['representation']}` gamma {float(row['gamma']):g}{deadline}"


def step_learners(results: Path) -> str:
    """compare_step_learners' parts per grid and scenario: the final bank, each learner against the best reference.

    The first table: expected and realised return, correct and abort rates, senses and moves per
    episode on the final bank, the learners of `STEP_OTHERS` beside (``part``). The second: each
    learner against the best tuned reference of its setting, paired on the final bank in its own
    folder (`pair`: Holm-adjusted over the folder's pairs of that setting), its plateau verdict
    (`_plateau`), and the difference split into the cost of moving and sensing and the rest
    (the report's expected term and aborts, `loss_source`).
    """
    lines, versus = [], []
    grids = sorted({(int(r), int(c)) for name in STEP_LEARNER_PARTS for f in parts(results, name)
                    for r, c in [f.name.rsplit("_", 1)[1].split("x")]})
    for rows_, cols_ in grids:
        size = f"{rows_}x{cols_}"
        folders = [results / f"{name}_{size}" for name in STEP_LEARNER_PARTS]
        folders = [f for f in folders if (f / "summary.csv").exists()]
        first = folders[0]  # the grid's first part committed: its references are listed (every part's are the same)
        summaries = {f.name: pd.read_csv(f / "summary.csv") for f in folders}
        curves = {f.name: _labelled_curves(f) for f in folders}
        paired = {f.name: pd.read_csv(f / "paired.csv") for f in folders}
        for scenario in sorted(summaries[first.name]["scenario"].unique()):
            rows = []
            for name, summary in summaries.items():
                mine = summary[summary["scenario"] == scenario]
                if name != first.name:  # the references once, from one part (the same bank, the same rows)
                    mine = mine[~mine["agent"].isin(REFERENCE_AGENTS)]
                rows += [(name, r) for _, r in mine.iterrows()]
            for other in STEP_OTHERS:
                folder = results / f"{other}_{size}"
                if (folder / "summary.csv").exists():
                    theirs = pd.read_csv(folder / "summary.csv")
                    theirs = theirs[(theirs["scenario"] == scenario) & ~theirs["agent"].isin(REFERENCE_AGENTS)]
                    rows += [(other, r) for _, r in theirs.iterrows()]
                    curves.setdefault(other, _labelled_curves(folder))
            rows.sort(key=lambda nr: -nr[1][f"{EXPECTED}_mean"])
            for name, r in rows:
                final = _final_bank(curves[name], r)
                lines.append([f"{r['rows']}x{r['cols']}", scenario, _step_display(r, name), f"`{name}`",
                              interval(r, EXPECTED), interval(r, "mean_return"), f"{r['correct_rate_mean']:.1%}",
                              rate(r["abort_rate_mean"]), f"{final['mean_sense'].mean():.1f}",
                              f"{final['mean_move'].mean():.1f}"])
            tuned = [r for name, r in rows if name == first.name and r["agent"].endswith("_tuned")]
            best = tuned[0]
            best_final = _final_bank(curves[first.name], best)
            for name, learner in rows:
                if name in STEP_OTHERS or learner["agent"] in REFERENCE_AGENTS:
                    continue
                difference = pair(paired[name], scenario, learner, best, prefix="expected_")
                mine = curves[name][curves[name]["label"] == label(learner)]
                final = _final_bank(curves[name], learner)
                acting = _acting(final) - _acting(best_final)
                report_part = (final[EXPECTED].mean() - best_final[EXPECTED].mean()) - acting
                versus.append([
                    f"{learner['rows']}x{learner['cols']}", scenario, _step_display(learner, name), best["agent"],
                    signed(*(difference[k] for k in ("mean", "low", "high"))), f"{difference['p_holm']:.2g}",
                    _verdict(difference), _plateau(mine, learner),
                    f"{final['mean_sense'].mean() - best_final['mean_sense'].mean():+.1f}",
                    f"{final['mean_move'].mean() - best_final['mean_move'].mean():+.1f}",
                    f"{acting:+.1f}", f"{report_part:+.1f}",
                    loss_source(acting, report_part, learner["abort_rate_mean"])])
    return (table(["grid", "scenario", "agent", "part", "expected return [95% CI]", "return [95% CI]", "correct",
                   "abort", "senses", "moves"], lines) + "\n"
            + table(["grid", "scenario", "learner", "best tuned reference", "expected return difference [95% CI]",
                     "Holm p", "verdict", "plateau (last block - block at half the budget)", "senses (difference)",
                     "moves (difference)", "moving and sensing (difference)", "report and aborts (difference)",
                     "where it loses"], versus))


def _plateau(curves: pd.DataFrame, learner: pd.Series) -> str:
    """`stats.plateau_verdict` of the learner's last test block against the block at half its budget."""
    by_block = learner_runs(curves, learner, EXPECTED)
    last = by_block.columns.max()
    half = min(by_block.columns, key=lambda b: (abs(b - last / 2), b))  # the test point at half the budget
    difference = stats.block_difference(by_block[last].to_numpy(), by_block[half].to_numpy())
    return f"{stats.plateau_verdict(difference)}: {signed(*difference)} (block {last} - {half})"


def presets(results: Path) -> str:
    """README.md's table of the presets: what each asks, its reading, budget and wall time on 2 cores."""
    from studies.catalogue import CATALOGUE
    from studies.presets import PRESETS

    lines = ["| preset | question | reading | budget | wall time on 2 cores |", "|---|---|---|---|---|"]
    for name, entry in CATALOGUE.items():
        readings = " and ".join(READING[r] for r in ("episode", "step") if any(p.latents == r for p in PRESETS[name]))
        lines.append(f"| `{name}` | {entry.description} | {readings} | {entry.budget} | {entry.wall} |")
    return "\n".join(lines) + "\n"


def scale_tuning(results: Path, configs: Path | None = None) -> str:
    """baselines/configs/README.md's table of the large-batch PPO studies (``ppo_scale_*.json``, `baselines.tune`).

    Per file: its setting, trials and env steps per trial, the validation score of trial 0 (the
    base config, untuned) and of the best trial, and the fields the best trial changed. The best
    of many trials on one validation bank is optimistic; a study measures it afresh.
    """
    configs = results.parent / "baselines" / "configs" if configs is None else configs
    body = []
    for path in sorted(configs.glob("ppo_scale_*.json")):
        record = json.loads(path.read_text())
        env, trials = record["env_kwargs"], record["all_trials"]
        values = [t["value"] for t in trials]
        best = int(np.argmax(values))
        changed = {k: v for k, v in trials[best]["params"].items() if trials[0]["params"].get(k) != v}
        changed_text = ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                                 for k, v in sorted(changed.items())) or "nothing"
        body.append([f"`{path.name}`", f"{env['rows']}x{env['cols']} `{env['representation']}` "
                     f"{READING[env['latents']]}", f"{len(trials)} x {record['timesteps']:,}",
                     f"{record['score']}, {record['objective']}", f"{values[0]:.1f}",
                     f"{values[best]:.1f} (trial {best})", f"{values[best] - values[0]:+.1f}", changed_text,
                     f"{sum(t['wall_s'] for t in trials) / 60:.0f} min"])
    return table(["file", "grid, observation, reading", "trials x env steps", "score", "trial 0 (the base)",
                  "best trial", "best - trial 0", "what the best trial changed", "wall of all trials"], body)


def _study(study: str, others: tuple[tuple[str, str], ...] = ()) -> dict[str, Callable[[Path], str]]:
    """A comparison study's four tables, named ``<table>_<study>``.

    Its final bank, its best learner against the best reference, every learner's plateau, and the
    ranking of its combined folder.
    """
    return {f"final_{study}": partial(compare.final_bank, study=study, others=others),
            f"versus_{study}": partial(compare.versus_best, study=study),
            f"plateaus_{study}": partial(compare.plateaus, study=study),
            f"ranking_{study}": partial(compare.ranking, folder=study)}


_COMPARE_LEARNERS = (("compare", "dqn"), ("compare", "ppo_sampled"))
"""`compare`'s learners that the later parts set beside their own."""
TABLES: dict[str, Callable[[Path], str]] = {
    "references_tuned": references_tuned, "compare_step": compare_step, "headroom": headroom,
    "compare_step_learners": step_learners,
    "compare_step_tuned": partial(compare_step, study="compare_step_tuned"),
    "parts_compare_step_tuned": partial(compare.versus_part, study="compare_step_tuned", base="compare_step",
                                        metric=EXPECTED),
    "compare_step_expected": partial(compare_step, study="compare_step_expected"),
    "parts_compare_step_expected": partial(compare.versus_part, study="compare_step_expected",
                                           base="compare_step_tuned", metric=EXPECTED),
    "ranking_compare_step": partial(compare.ranking, folder="compare_step", expected=True),
    **{f"ranking_{folder}": partial(compare.ranking, folder=folder, expected=True)
       for folder in ("compare_step_all_3x3", "compare_step_all_5x5", "compare_step_all_10x10", "compare_step_all")},
    "ceiling": thesis.ceiling, "references_both": thesis.references_both, "ablation": thesis.ablation,
    **{f"set_{name}": partial(thesis.thesis_set, name=name)
       for name in ("a1_2x2", "a1_3x3", "a2_2x2", "a2_3x3", "b_reps", "b_models", "c")},
    "full_parts": compare.full_parts,
    "ranking_compare_full_parts": partial(compare.ranking, folder="compare_full_parts"),
    **_study("compare"),
    **_study("compare_tuned", (("compare", "dqn"), ("compare", "ppo"), ("compare", "ppo_sampled"))),
    **_study("compare_qrdqn", _COMPARE_LEARNERS),
    **_study("compare_soft"),
    **_study("compare_wrong_qrdqn", _COMPARE_LEARNERS),
    **_study("compare_rppo", (("compare", "ppo_sampled"), ("compare_qrdqn", "qrdqn"))),
    **_study("compare_rppo_models"),
    **_study("compare_belief", _COMPARE_LEARNERS),
    "parts_compare_belief": partial(compare.versus_part, study="compare_belief"),
    **_study("compare_argmax"),
    "parts_compare_argmax": partial(compare.versus_part, study="compare_argmax"),
    "final_compare_bc": partial(compare.final_bank, study="compare_bc"),
    "pairs_compare_bc": partial(compare.pairs, study="compare_bc", wanted=(
        ("ppo_bc_sampled", compare.BEST_REFERENCE), ("ppo_bc", compare.BEST_REFERENCE),
        ("ppo_bc_sampled", "ppo_sampled"), ("ppo_bc", "ppo"))),
    "clone_compare_bc": partial(compare.clone_blocks, study="compare_bc", learners=("ppo_bc", "ppo_bc_sampled")),
    "ranking_compare_bc": partial(compare.ranking, folder="compare_bc"),
    # compare_scale: PPO at 40x compare's budget; its parts rank beside compare's learners, and
    # its combined folder ranks its three parts together.
    "final_compare_scale": partial(compare.final_bank, study="compare_scale", others=(
        ("compare", "ppo_sampled"), ("compare", "ppo"), ("compare", "dqn"))),
    "versus_compare_scale": partial(compare.versus_best, study="compare_scale"),
    "plateaus_compare_scale": partial(compare.plateaus, study="compare_scale"),
    "parts_compare_scale": partial(compare.versus_part, study="compare_scale",
                                   same={"ppo_scale": "ppo", "ppo_scale_sampled": "ppo_sampled"}),
    "ranking_compare_scale": partial(compare.ranking, folder="compare_scale"),
    "imitation": thesis.imitation, "wall_times": thesis.wall_times, "pending_parts": thesis.pending_parts,
}
"""results/README.md's tables: name (its markers' name) -> the function that writes it from a results folder."""
README_TABLES: dict[str, Callable[[Path], str]] = {"presets": presets}
"""README.md's tables, the same way."""
DOCUMENTS = {RESULTS / "README.md": TABLES, RESULTS.parent / "README.md": README_TABLES,
             RESULTS.parent / "baselines" / "configs" / "README.md": {"scale_tuning": scale_tuning}}
"""Every file with generated tables -> its tables."""


def _reading(tables: dict[str, Callable[[Path], str]], results: Path) -> dict[str, Callable[[], str]]:
    """``tables`` bound to the results folder they read (the writers `leak_env.files.render_marked` calls)."""
    return {name: partial(write, results) for name, write in tables.items()}


def render(text: str, results: Path = RESULTS, tables: dict[str, Callable[[Path], str]] = TABLES
           ) -> tuple[str, list[str]]:
    """``text`` with every marked table of ``tables`` rewritten from ``results``; the names of those that changed."""
    return render_marked(text, _reading(tables, results))


def report(readme: Path = RESULTS / "README.md", check: bool = False,
           tables: dict[str, Callable[[Path], str]] = TABLES, results: Path | None = None) -> list[str]:
    """Write (or with ``check``, only compare) the generated ``tables`` of ``readme``; the names that differ.

    ``results``: the folder the tables read (default: ``readme``'s own folder).
    """
    readme = Path(readme)
    results = readme.parent if results is None else results
    return write_marked(readme, _reading(tables, results), check)


def report_all(check: bool = False) -> dict[Path, list[str]]:
    """`report` of every file of `DOCUMENTS`: file -> the names of its tables that differ."""
    return {path: report(path, check, tables, RESULTS) for path, tables in DOCUMENTS.items()}

