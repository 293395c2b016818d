"""The tables of results/README.md's thesis sections, reference policies, imitation runs and wall times.

The thesis's sets (``thesis_<set>`` under reading A, ``thesis_step_<set>`` under B) report the
last test block, mean over the runs; the reference policies the 1,000 episodes of the shared
bank; the imitation runs one CSV per command (``imitation/*.csv``); the wall times each part's
``meta.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from studies import stats
from studies.report_format import READING, interval, table
from studies.summary import ceiling_interval

GAMMAS = (0.99, 1.0)
_KEY = ["rows", "cols", "scenario", "representation", "gamma"]


def _summaries(results: Path, first: str, pattern: str | None = None) -> pd.DataFrame:
    """The summary rows of ``first`` followed by those of every other folder matching ``pattern``, once each."""
    frames = [pd.read_csv(results / first / "summary.csv")]
    frames += [pd.read_csv(f / "summary.csv") for f in sorted(results.glob(pattern or first))
               if f.name != first and (f / "summary.csv").exists()]
    rows = pd.concat(frames, ignore_index=True)
    rows["gamma"] = rows["gamma"].astype(float)
    return rows.drop_duplicates(_KEY, keep="first").set_index(_KEY)


def _learner_cell(rows: pd.DataFrame, key: tuple) -> str:
    if key not in rows.index:
        return ""
    r = rows.loc[key]
    return f"{interval(r, 'mean_return', 0)}, {r['correct_rate_mean']:.1%} correct, {r['abort_rate_mean']:.0%} abort"


def thesis_set(results: Path, name: str) -> str:
    """One set of the thesis under both readings and both gammas: a row per setting and representation.

    Under B a setting the set's folder lacks (Set A 7.2's tabular rows are Set A 7.1's) comes
    from the other ``thesis_step_*`` folders of the same grid.
    """
    a = _summaries(results, f"thesis_{name}", "thesis_[!s]*")
    b = _summaries(results, f"thesis_step_{name}", "thesis_step_*")
    own = pd.read_csv(results / f"thesis_{name}" / "summary.csv")
    several = own["scenario"].nunique() > 1
    keys = own.drop_duplicates(["rows", "cols", "scenario", "representation"])
    body = []
    for _, k in keys.iterrows():
        setting = [f"{k['rows']}x{k['cols']}"] + ([k["scenario"]] if several else []) + [k["representation"]]
        body.append(setting + [_learner_cell(rows, (k["rows"], k["cols"], k["scenario"], k["representation"], g))
                               for rows in (a, b) for g in GAMMAS])
    header = ["grid"] + (["scenario"] if several else []) + ["representation"]
    return table(header + [f"{r}, gamma {g:g}" for r in "AB" for g in GAMMAS], body)


def references_both(results: Path) -> str:
    """The untuned reference policies under both readings: mean return [95% CI over episodes], correct reports."""
    rows = {latents: pd.read_csv(results / f"references_{latents}" / "summary.csv") for latents in READING}
    grids = sorted({(r, c) for r, c in rows["episode"][["rows", "cols"]].itertuples(index=False)})
    body = []
    for agent in rows["episode"]["agent"].unique():
        cells = []
        for r, c in grids:
            for latents in READING:
                frame = rows[latents]
                mine = frame[(frame["agent"] == agent) & (frame["rows"] == r) & (frame["cols"] == c)]
                cells.append(f"{interval(mine.iloc[0], 'mean_return', 0)}, {mine.iloc[0]['correct_rate_mean']:.0%}"
                             if len(mine) else "")
        body.append([agent] + cells)
    return table(["policy"] + [f"{r}x{c} {READING[latents]}" for r, c in grids for latents in READING], body)


def ceiling(results: Path) -> str:
    """The information ceiling's share of correct reports per grid and reading, with its 95% interval.

    `studies.summary.ceiling_interval`: exact up to 3x3 (no interval), else Monte Carlo.
    """
    refs = pd.read_csv(results / "references_episode" / "summary.csv")
    grids = sorted({(r, c) for r, c in refs[["rows", "cols"]].itertuples(index=False)})
    body = []
    for r, c in grids:
        cells = [ceiling_interval(r, c, latents) for latents in READING]
        body.append([f"{r}x{c}"] + [f"{mean:.1%} (exact)" if low == high else f"{mean:.1%} [{low:.1%}, {high:.1%}]"
                                    for mean, low, high in cells])
    return table(["grid"] + [f"correct, reading {READING[latents]}" for latents in READING], body)


ABLATIONS = {"30-step learning deadline": ("deadline", "ego_0"), "double Q": ("double_q", "ego_0"),
             "evidence feature (`ego_0+t`)": ("evidence", "ego_0+t")}
"""An ablation's column -> its folders ``ablation_<name>_<latents>`` and the representation they learn on."""


def ablation(results: Path) -> str:
    """The thesis protocol on ``ego_0`` beside each ablation's one change, and wait and seek.

    A row per grid, reading and gamma of the ablation folders.
    """
    body = []
    for latents, reading in READING.items():
        prefix = "thesis_" if latents == "episode" else "thesis_step_"
        protocol = _summaries(results, f"{prefix}a2_2x2", f"{prefix}a2_*")
        changed = [(_summaries(results, f"ablation_{name}_{latents}"), representation)
                   for name, representation in ABLATIONS.values()]
        references = pd.read_csv(results / f"references_{latents}" / "summary.csv").set_index(
            ["agent", "rows", "cols", "scenario"])
        for rows, cols, scenario, _, gamma in changed[0][0].index:
            cells = [_learner_cell(protocol, (rows, cols, scenario, "ego_0", gamma))]
            cells += [_learner_cell(frame, (rows, cols, scenario, representation, gamma))
                      for frame, representation in changed]
            cells += [interval(references.loc[(agent, rows, cols, scenario)], "mean_return", 0)
                      for agent in ("wait", "seek")]
            body.append(((rows, reading, gamma), [f"{rows}x{cols}", reading, f"{gamma:g}"] + cells))
    return table(["grid", "reading", "gamma", "thesis protocol", *ABLATIONS, "wait", "seek"],
                 [cells for _, cells in sorted(body)])


def _span(values: np.ndarray, form: str) -> str:
    """``low-high`` of ``values`` in ``form`` (one value where they agree to that precision)."""
    low, high = format(values.min(), form), format(values.max(), form)
    return low if low == high else f"{low}-{high}"


def imitation(results: Path) -> str:
    """Every imitation run (``imitation/*.csv``): how well the clone copies seek, closed-loop on the final bank."""
    runs = sorted((pd.read_csv(f) for f in (results / "imitation").glob("*.csv")),
                  key=lambda r: (r["rows"].iloc[0], r["representation"].iloc[0], r["rounds"].iloc[0]))
    body = []
    for r in runs:
        difference = stats.mean_over_runs(r["diff_mean"].to_numpy())
        collection = "seek only" if r["rounds"].iloc[0] == 0 else f"seek + {r['rounds'].iloc[0]} DAgger rounds"
        body.append([f"{r['rows'].iloc[0]}x{r['cols'].iloc[0]} `{r['representation'].iloc[0]}`", collection,
                     _span(r["train_accuracy"], ".3f"), ", ".join(f"{v:.0f}" for v in r["clone_return"]),
                     _span(r["clone_correct_rate"], ".1%"), _span(r["clone_abort_rate"], ".1%"),
                     f"{r['teacher_return'].iloc[0]:.0f}", f"{stats.TOO_FEW_RUNS}: {difference.mean:+.1f}"
                     if np.isnan(difference.ci_low) else
                     f"{difference.mean:+.1f} [{difference.ci_low:+.1f}, {difference.ci_high:+.1f}]"])
    return table(["grid, observation", "collection", "train accuracy", "clone return, per run seed", "correct",
                  "aborts", "seek", "clone - seek [95% CI over run seeds]"], body)


WALL_NOTES = {
    "ablation_evidence_step": "both evidence parts on one worker beside two other studies and the tests",
    "compare_3x3": "some of the jobs ran in an earlier, stopped invocation of the same commit, beside the tests",
    "compare_belief_3x3": "one worker beside the two of `compare_rppo_models`",
    "compare_bc_10x10": "the 3x3 and 5x5 parts' runs were kept",
    "compare_rppo_models_3x3": "partly beside `compare_belief` and the imitation runs",
    "compare_rppo_models_10x10": "the 3x3 and 5x5 parts' runs were kept; partly beside the imitation runs",
    "compare_rppo_10x10": "uncommitted changes to tests only; partly beside the imitation runs",
    "compare_soft_3x3": "uncommitted changes to no code a job runs",
    "compare_scale_3x3": "two workers, beside figure redraws for its first 20 minutes",
    "compare_scale_5x5": "one worker, beside the two of `compare_step_10x10` for its first 25 minutes, and tests",
    "compare_scale_10x10": "a first invocation on one worker was stopped after 5.5 minutes, no job finished; "
                           "this one on two workers",
    "compare_step_5x5": "two workers beside compile-time benchmarks and tests (load 4 to 6)",
    "compare_step_10x10": "two workers beside figure redraws and tests, and for its last 25 minutes beside "
                          "`compare_scale_5x5` on a third process (load about 3)",
    "compare_step_3x3": "its first PPO jobs in an earlier invocation beside the reference tuning; `mixed`",
    "compare_step_sb3_3x3": "two workers beside compile-time measurements and tests (load about 3); its linear "
                            "Q parts ran in this invocation before the tuned references were added to them",
    "compare_step_linear_3x3": "one worker beside `compare_step_sb3_3x3`, re-run with the tuned references "
                               "beside its learners (a study file of the preset's two linear Q parts)",
    "compare_step_deadline_3x3": "with `compare_step_linear_3x3`, its tuned references copied from there",
    "compare_step_sb3_5x5": "two workers, the grid's three parts in one pool, beside edits and short tests (load "
                            "about 2.3), on an AMD EPYC with AVX-512 (the 3x3 parts ran on one with AVX2 only)",
    "compare_step_sb3_10x10": "two workers, the grid's parts but RecurrentPPO's in one pool, beside edits and short "
                              "tests (load about 2.2), on an AMD EPYC with AVX-512; its `git_dirty` is the "
                              "worktree's link to the main checkout's .venv, no code",
    "compare_step_rppo_10x10": "two workers beside edits and short tests, on an AMD EPYC with AVX-512; its "
                               "`git_dirty` is the worktree's link to the main checkout's .venv, no code",
    "compare_step_tuned_3x3": "two workers beside edits and short tests (load about 2.5), on an AMD EPYC with "
                              "AVX-512 (compare_step_3x3's untuned PPO ran on one too)",
    "compare_step_tuned_5x5": "two workers beside short tests and a profiling of PPO (load about 2.5), on an AMD "
                              "EPYC with AVX-512 (compare_step_5x5's untuned PPO ran on one with AVX2 only)",
    "compare_step_expected_3x3": "two workers beside a pytest run of five test files and a figure drawing (load "
                                 "about 3), on an AMD EPYC with AVX-512, as compare_step_tuned_3x3",
    "compare_step_expected_5x5": "two workers, beside short tests and report runs for its first 20 minutes, "
                                 "on an AMD EPYC with AVX-512, as compare_step_tuned_5x5; its jobs took about "
                                 "a fifth longer than compare_step_tuned_5x5's",
    "compare_tuned_3x3": "the commit of a sitting that did not land, whose code is bb350ab's on main",
    "references_tuned_episode": "one worker, beside `compare_step_3x3` and the reference tuning",
    "thesis_a2_2x2": "re-run for `paired.csv`'s Holm and effect-size columns; the other CSVs byte-identical",
    "thesis_b_models": "re-run for `paired.csv`'s Holm and effect-size columns; the other CSVs byte-identical",
    "thesis_b_reps": "re-run for `paired.csv`'s Holm and effect-size columns; the other CSVs byte-identical",
    "thesis_step_b_models": "its `ego_2` jobs at c8b3c6f, its `ego_1` jobs at e53a9ab",
}
"""A part's wall-time note: what its ``meta.json`` cannot say (what ran beside it, why it was re-run)."""


def _commits(meta: dict) -> set[str]:
    """The commit a part ran at, or the commits of its runs where it is `mixed`."""
    if meta.get("git_commit"):
        return {meta["git_commit"][:7]}
    return {run["git_commit"][:7] for run in (meta.get("provenance_per_run") or {}).values() if run.get("git_commit")}


def _job_seconds(meta: dict) -> float:
    """A part's job-seconds: the sum of its runs' own walls (``meta.json``'s ``wall_s_per_run``)."""
    return sum((meta.get("wall_s_per_run") or {}).values())


def wall_times(results: Path) -> str:
    """Every invocation that last wrote a part (``meta.json``): start, commit, wall seconds, each part's job-seconds.

    Parts run in one invocation (one pool of workers) share its wall time; a part's job-seconds
    are the sum of its runs' own (``wall_s_per_run``, kept runs of earlier invocations included).
    """
    invocations: dict[tuple, list[tuple[str, dict]]] = {}
    for path in sorted(results.glob("*/meta.json")):
        meta = json.loads(path.read_text())
        invocations.setdefault((meta["started"], meta["wall_s_this_invocation"]), []).append((path.parent.name, meta))
    body = []
    for (started, wall), members in sorted(invocations.items()):
        job_seconds = ", ".join(f"`{name}` {_job_seconds(meta):,.0f}" for name, meta in members)
        notes = "; ".join(f"`{name}`: {WALL_NOTES[name]}" for name, _ in members if name in WALL_NOTES)
        body.append([started[:16].replace("T", " "), ", ".join(sorted(set().union(*(_commits(m) for _, m in members)))),
                     f"{wall:,.0f}", job_seconds, notes])
    return table(["started (UTC)", "commit", "wall s", "job-seconds per part", "note"], body)


PENDING_PRESETS = ("compare_step", "compare_step_tuned", "compare_step_expected", "compare_step_learners",
                   "compare_scale")
"""The combined presets of the comparison at scale whose uncommitted parts `pending_parts` estimates."""


def _job_key(spec) -> tuple:
    """What a job's wall depends on most: the agent, the grid, its budget and how many run seeds it holds.

    Its test schedule (``block_steps``, ``test_episodes``, ``final_test_episodes``), options and
    reading are left out, so that a part has counterparts at all; the estimate is the coarser for it.
    """
    return (spec.agent, spec.rows, spec.cols, spec.budget, spec.timesteps, spec.learning_episodes, len(spec.seeds))


def committed_job_walls(results: Path) -> dict[tuple, list[tuple[float, str]]]:
    """`_job_key` -> (wall seconds, ``folder (reading)``) of every committed job (``wall_s_per_run``)."""
    from studies.config import StudyConfig

    walls: dict[tuple, list[tuple[float, str]]] = {}
    for path in sorted(results.glob("*/meta.json")):
        per_run = json.loads(path.read_text()).get("wall_s_per_run") or {}
        if not per_run:
            continue
        config = StudyConfig.from_json((path.parent / "config.json").read_text())
        for spec in config.runs():
            if spec.run_id in per_run:
                walls.setdefault(_job_key(spec), []).append(
                    (per_run[spec.run_id], f"{path.parent.name} ({READING[spec.latents]})"))
    return walls


def _folders(names: list[str], shown: int = 2) -> str:
    return ", ".join(names[:shown]) + (f" and {len(names) - shown} more" if len(names) > shown else "")


def pending_parts(results: Path, presets: tuple[str, ...] = PENDING_PRESETS, workers: int = 2) -> str:
    """Each part of ``presets`` with no committed ``meta.json``: its jobs' estimated job-seconds and wall.

    A job is estimated by the median wall of the committed jobs of the same agent, grid, budget and
    number of run seeds (`_job_key`), whatever their reading or options: an estimate, not a
    measurement; a job without such a counterpart is left out, and its part's figures are lower
    bounds ("at least"). The wall on ``workers`` is the job-seconds shared evenly, or the longest
    job where that is longer. The last two rows: every part not yet run (``none`` once every part
    is committed), and the job-seconds the committed parts of ``presets`` measured.
    """
    from studies.presets import preset

    walls = committed_job_walls(results)
    body, committed, pending, short = [], 0.0, 0.0, False
    for name in presets:
        for part in preset(name):
            meta = results / part.name / "meta.json"
            if meta.exists():
                committed += _job_seconds(json.loads(meta.read_text()))
                continue
            seconds, unknown, by_agent, basis = [], [], {}, {}
            for spec in part.runs():
                found = walls.get(_job_key(spec))
                if not found:
                    unknown.append(spec.agent)
                    continue
                wall = float(np.median([w for w, _ in found]))
                seconds.append(wall)
                by_agent[spec.agent] = by_agent.get(spec.agent, 0.0) + wall
                basis.setdefault(spec.agent, sorted({folder for _, folder in found}))
            total, more = sum(seconds), "at least " if unknown else ""
            pending, short = pending + total, short or bool(unknown)
            top = max(by_agent, key=by_agent.get) if by_agent else None
            largest = "" if top is None else f"{top} {by_agent[top]:,.0f} (from {_folders(basis[top])})"
            body.append([f"`{part.name}`", f"{len(part.runs())}", f"{more}{total:,.0f}",
                         f"{more}{max(total / workers, max(seconds, default=0.0)) / 3600:.1f} h",
                         ", ".join(f"{agent} x{unknown.count(agent)}" for agent in sorted(set(unknown))) or "none",
                         largest])
    more = "at least " if short else ""
    body.append(["all of them", "", f"{more}{pending:,.0f}", f"{more}{pending / workers / 3600:.1f} h", "", ""]
                if body else ["none: every part is committed", "", "", "", "", ""])
    body.append(["the parts committed (measured)", "", f"{committed:,.0f}", f"{committed / workers / 3600:.1f} h", "",
                 ""])
    return table(["part not yet run", "jobs", "estimated job-seconds", f"estimated wall, {workers} workers",
                  "jobs without a committed counterpart", "largest agent's job-seconds (its counterparts)"], body)
