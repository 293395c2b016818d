"""Summaries of a study's ``tests.csv``: per-setting intervals, normalised scores, pairings.

Writes, next to it:

- ``curves.csv``: per run and test block, the learning curves (and a row per run for the final
  bank, ``bank="final"``, where the study has one);
- ``summary.csv``: per agent x setting, on the final bank (or the last test block of a study
  without one): mean return, chance of a correct
  report, abort rate, mean length and normalised score, each with a 95% bootstrap interval
  over runs (over the bank's test episodes for a deterministic policy's identical runs, each
  episode once, its values averaged over the runs; none, and "runs < 5", for fewer than five
  runs);
- ``paired.csv``: differences between agents on the shared bank, effect sizes, Holm-adjusted
  p-values;
- ``aggregate.csv``: median, IQM, mean and optimality gap of normalised scores across settings
  and probabilities of improvement, with stratified-bootstrap intervals (`studies.stats`).

`resummarise` rewrites the summaries of a committed folder, which has ``curves.csv`` but not
``tests.csv``; `replay_summary` re-plays its deterministic reference policies' bank for their
intervals over episodes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from functools import lru_cache
from itertools import combinations
from pathlib import Path

import pandas as pd

from studies import stats
from studies.config import RunSpec
from studies.harness import atomic_write

SETTING = ["rows", "cols", "scenario"]
AGENT = ["agent", "representation", "gamma"]
CEILING_SAMPLES = 20_000
CEILING_SEED = 20_240_601
COMBINED_RUNS = "scores.csv"
"""Per-run scores of a combined folder (`combine`)."""
FINAL_BANK = "final"
"""``bank`` of the test rows of a study's final bank (``final_test_episodes``); test blocks' rows
read ``"block"`` there (or have no ``bank`` column, in studies without a final bank)."""


@lru_cache(maxsize=None)
def ceiling_return(rows: int, cols: int, latents: str = "episode") -> float:
    """``-1000 * (1 - accuracy)`` of the information ceiling (Monte Carlo, fixed seed).

    ``latents`` is the study's reading of Mother Nature: under reading B (``"step"``) Gas
    itself becomes known, a higher ceiling (`baselines.information_ceiling`).
    """
    from baselines import information_ceiling

    accuracy = information_ceiling(rows, cols, CEILING_SAMPLES, CEILING_SEED, latents=latents)[0]
    return -1000.0 * (1.0 - accuracy)


CEILING_TABLE_SAMPLES = 200_000
"""Monte Carlo worlds of the ceilings the reports print (`ceiling_interval`), beyond 3x3."""


def ceiling_interval(rows: int, cols: int, latents: str = "episode") -> tuple[float, float, float]:
    """The ceiling's share of correct reports, ``(accuracy, ci_low, ci_high)``, as the reports print it.

    Exact up to 3x3 (``ci_low == ci_high``), else `CEILING_TABLE_SAMPLES` Monte Carlo worlds with a
    95% Wilson interval (`baselines.ceiling_estimate`). The normalised scores keep `ceiling_return`'s
    fixed 20,000-world estimate, a scale whose value the committed summaries were computed with:
    on 3x3 it lies 0.2 (reading A) and 0.3 (B) points of accuracy above the exact ceiling.
    """
    from baselines import ceiling_estimate

    return ceiling_estimate(rows, cols, CEILING_TABLE_SAMPLES, CEILING_SEED, latents=latents)


def ceiling_bound(rows: int, cols: int, latents: str = "episode") -> tuple[float, float, float]:
    """The ceiling's return bound ``-1000 * (1 - accuracy)`` with its 95% interval, as printed and drawn.

    From `ceiling_interval`: what the tables print and the figures draw.
    """
    return tuple(-1000.0 * (1.0 - a) for a in ceiling_interval(rows, cols, latents))


def study_latents(folder: Path) -> str:
    """The reading of Mother Nature a study folder ran under (its ``config.json``; A if absent)."""
    path = Path(folder) / "config.json"
    if not path.exists():
        return "episode"
    return json.loads(path.read_text()).get("latents", "episode")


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
    if "bank" in frame:
        frame["bank"] = frame["bank"].fillna("block")
    return frame


def last_block(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows a run is ranked by: its final bank where it played one, else its last test block.

    Works on ``tests.csv`` rows and ``curves.csv`` rows alike; a frame without a ``bank`` column
    (a study without ``final_test_episodes``) has test blocks only.
    """
    keys = AGENT + SETTING + ["run_seed"]
    if "bank" in frame:
        final = frame["bank"] == FINAL_BANK
        has_final = final.groupby([frame[k] for k in keys], dropna=False).transform("any")
        frame = frame[final | ~has_final]
    last = frame.groupby(keys, dropna=False)["block"].transform("max")
    return frame[frame["block"] == last].copy()


def block_rows(frame: pd.DataFrame) -> pd.DataFrame:
    """The test blocks of ``frame`` (tests or curves), without the final bank: the learning curves."""
    return frame[frame["bank"] != FINAL_BANK] if "bank" in frame else frame


def curves_table(frame: pd.DataFrame) -> pd.DataFrame:
    """Per run and test block: mean return, correct and abort rates, mean length.

    These are the learning curves, small enough to commit where the per-episode ``tests.csv``
    is not.
    """
    keys = AGENT + SETTING + ["run_seed", "block", "learning_episodes", "learning_steps"]
    keys += ["bank"] if "bank" in frame else []  # the final bank is a row of its own
    return frame.groupby(keys, sort=True).agg(
        mean_return=("return", "mean"),
        correct_rate=("outcome", lambda s: float((s == "correct").mean())),
        abort_rate=("outcome", lambda s: float((s == "abort").mean())),
        mean_length=("length", "mean"),
        mean_sense=("sense", "mean"),
        mean_move=("move", "mean"),
        episodes=("return", "size"),
        **_expected(frame),
    ).reset_index()


def _expected(tests: pd.DataFrame) -> dict[str, tuple[str, str]]:
    """The aggregation of `EXPECTED` where the rows have ``expected_return`` (studies since it exists)."""
    return {EXPECTED: ("expected_return", "mean")} if has_expected(tests) else {}


def has_expected(tests: pd.DataFrame) -> bool:
    """Whether every row of ``tests`` has an ``expected_return``.

    A study resumed across the change that added it holds rows without one: its tables then leave
    the expected return out rather than average a part of the rows.
    """
    return "expected_return" in tests and bool(tests["expected_return"].notna().all())


def per_run(tests: pd.DataFrame, latents: str = "episode") -> pd.DataFrame:
    """One row per run: its mean return, correct rate, abort rate and length, normalised score."""
    grouped = tests.groupby(AGENT + SETTING + ["run_seed"], sort=True)
    runs = grouped.agg(
        mean_return=("return", "mean"),
        correct_rate=("outcome", lambda s: float((s == "correct").mean())),
        abort_rate=("outcome", lambda s: float((s == "abort").mean())),
        mean_length=("length", "mean"),
        episodes=("return", "size"),
        **_expected(tests),
    ).reset_index()
    return _with_normalised(runs, latents)


def _with_normalised(runs: pd.DataFrame, latents: str = "episode") -> pd.DataFrame:
    """``runs`` with each run's ``normalised_score`` (of its mean return; of its expected return too, where present)."""
    for metric, score in SCORES.items():
        if metric in runs:
            runs[score] = [
                float(stats.normalised_score(getattr(r, metric), report_at_once_return(r.rows, r.cols),
                                             ceiling_return(r.rows, r.cols, latents)))
                for r in runs.itertuples()
            ]
    return runs


EPISODE_METRICS = ("mean_return", "correct_rate", "abort_rate", "mean_length")
"""The metrics of `summary_table`; ``normalised_score`` follows from ``mean_return``."""
EXPECTED = "mean_expected_return"
"""The metric of the expected return given the readings (`leak_env.evaluation.report_adjustment`):
the return's expectation with a report's 0 / -1000 noise taken out. Studies whose rows have
``expected_return`` carry it beside the realised return in every table, and their pairings and
rankings read it first (``expected_*`` columns of ``paired.csv``, ``expected_*`` metrics of
``aggregate.csv``); older studies' tables are as they were."""
SCORES = {"mean_return": "normalised_score", EXPECTED: "normalised_expected_score"}
"""Metric -> the name of its normalised score (0 = report at once, 1 = the information ceiling)."""


def metrics_of(frame: pd.DataFrame) -> tuple[str, ...]:
    """`EPISODE_METRICS`, and `EXPECTED` where ``frame`` (runs or episodes) has it."""
    return EPISODE_METRICS + ((EXPECTED,) if EXPECTED in frame else ())


def episode_values(tests: pd.DataFrame) -> pd.DataFrame:
    """Per test episode, the values `metrics_of` averages (outcomes as 0/1)."""
    extra = {EXPECTED: tests["expected_return"]} if has_expected(tests) else {}
    return tests.assign(mean_return=tests["return"], correct_rate=(tests["outcome"] == "correct").astype(float),
                        abort_rate=(tests["outcome"] == "abort").astype(float), mean_length=tests["length"],
                        **extra)


def episode_means(tests: pd.DataFrame) -> pd.DataFrame:
    """Per agent x setting x test episode (``episode_seed``): `EPISODE_METRICS` averaged over runs.

    The episodes keep the order of their first rows (the bank's), so one run's episodes are
    bootstrapped in the order it played them.
    """
    keys = AGENT + SETTING + ["episode_seed"]
    values = episode_values(tests)
    return values.groupby(keys, sort=False)[list(metrics_of(values))].mean().reset_index()


def bank_intervals(episodes: pd.DataFrame) -> dict[str, stats.Interval]:
    """Bootstrap intervals of every metric over a bank's episodes (one setting's `episode_means`)."""
    return {m: stats.bootstrap_mean(episodes[m].to_numpy()) for m in metrics_of(episodes)}


def _episode_intervals(tests: pd.DataFrame) -> Callable[[tuple], dict[str, stats.Interval]]:
    """Per agent x setting key: bootstrap intervals of every metric over the bank's episodes.

    Each episode counts once, its values averaged over the runs: the identical runs of a
    deterministic policy are copies of the same episodes, and resampling the copies pooled would
    narrow the interval by about sqrt(runs).
    """
    grouped = episode_means(tests).groupby(AGENT + SETTING, sort=True)
    return lambda key: bank_intervals(grouped.get_group(key))


def summary_table(
    runs: pd.DataFrame, over_episodes: Callable[[tuple], dict[str, stats.Interval]], latents: str = "episode"
) -> pd.DataFrame:
    """Per agent x setting: every metric with ``_mean``, ``_ci_low`` and ``_ci_high`` columns.

    ``ci_over`` says what an interval is over: ``runs`` (at least `stats.MIN_RUNS` runs that
    differ), ``episodes`` (the runs of a deterministic policy are identical, so their spread
    says nothing; the interval is over the bank's test episodes, each once with its values
    averaged over the runs, from ``over_episodes(key)``: `_episode_intervals`), or
    "runs < 5" (a learner with fewer runs: no interval, since that of two runs is their
    minimum and maximum). The normalised score is an affine map of the mean return, and so
    is its interval.
    """
    out = []
    for key, group in runs.groupby(AGENT + SETTING, sort=True):
        row = dict(zip(AGENT + SETTING, key, strict=True))
        row["runs"] = len(group)
        identical = group["mean_return"].nunique() == 1 and (len(group) > 1 or row["gamma"] == "na")
        if identical:
            row["ci_over"], intervals = "episodes", over_episodes(key)
        else:
            row["ci_over"] = "runs" if len(group) >= stats.MIN_RUNS else stats.TOO_FEW_RUNS
            intervals = {m: stats.mean_over_runs(group[m].to_numpy()) for m in metrics_of(group)}
        for metric, interval in intervals.items():
            row[f"{metric}_mean"], row[f"{metric}_ci_low"], row[f"{metric}_ci_high"] = interval
        low, high = report_at_once_return(row["rows"], row["cols"]), ceiling_return(row["rows"], row["cols"], latents)
        for metric, score in SCORES.items():
            if metric in intervals:
                for part in ("mean", "ci_low", "ci_high"):
                    row[f"{score}_{part}"] = float(stats.normalised_score(row[f"{metric}_{part}"], low, high))
        out.append(row)
    return pd.DataFrame(out)


def paired_table(tests: pd.DataFrame) -> pd.DataFrame:
    """Per setting and pair of agents: paired difference of return on the shared bank.

    Each pair has the mean difference (a - b) with a bootstrap interval, Cohen's d_z with a
    bootstrap interval, the two-sided paired t-test's p-value and its Holm-adjusted value over
    every pair of the setting (``holm_family`` pairs): ``significant`` is the adjusted p < 0.05.
    Where the rows have ``expected_return`` the same columns prefixed ``expected_`` pair it (its
    own Holm family), and those are the ones to read: far less noise, the same expectation.
    """
    values = [("return", "")] + ([("expected_return", "expected_")] if has_expected(tests) else [])
    out = []
    for key, group in tests.groupby(SETTING, sort=True):
        rows: list[dict] = []
        for column, prefix in values:
            by_agent = group.groupby(AGENT + ["episode_seed"])[column].mean().unstack(AGENT)
            by_agent = by_agent.dropna(axis=0)
            pairs = []
            for a, b in combinations(sorted(by_agent.columns, key=str), 2):
                x, y = by_agent[a].to_numpy(), by_agent[b].to_numpy()
                diff, effect = stats.paired_difference(x, y), stats.paired_effect_size(x, y)
                pairs.append({
                    **dict(zip(SETTING, key, strict=True)),
                    "agent_a": "/".join(map(str, a)), "agent_b": "/".join(map(str, b)),
                    "episodes": len(by_agent), f"{prefix}diff_mean": diff.mean, f"{prefix}diff_ci_low": diff.ci_low,
                    f"{prefix}diff_ci_high": diff.ci_high, f"{prefix}effect_size_dz": effect.mean,
                    f"{prefix}effect_size_ci_low": effect.ci_low, f"{prefix}effect_size_ci_high": effect.ci_high,
                    f"{prefix}p_value": stats.paired_p_value(x, y),
                })
            adjusted = stats.holm([r[f"{prefix}p_value"] for r in pairs])
            for r, p in zip(pairs, adjusted, strict=True):
                r.update({f"{prefix}p_holm": p, f"{prefix}holm_family": len(pairs),
                          f"{prefix}significant": bool(p < 0.05)})
            if rows:  # the same pairs, in the same order: one row each
                for row, pair in zip(rows, pairs, strict=True):
                    row.update(pair)
            else:
                rows = pairs
        out.extend(rows)
    return pd.DataFrame(out)


def aggregate_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Across settings, per agent: rliable's aggregates and probabilities of improvement.

    Long form, one row per agent and ``metric``: ``median``, ``iqm``, ``mean`` and
    ``optimality_gap`` of normalised scores (``other`` empty), and ``p_improvement`` = P(agent
    > ``other``), for every ordered pair; each with a stratified-bootstrap 95% interval, or
    "runs < 5" in ``ci_over`` and no interval. Only agents run on every setting with the same
    seeds enter (the scores form one (runs, tasks) array per agent).
    """
    runs = runs.assign(task=runs[SETTING].astype(str).agg("-".join, axis=1))
    runs = runs.assign(label=runs[AGENT].astype(str).agg("/".join, axis=1))
    tasks = sorted(set(runs["task"]))
    out: list[dict] = []
    for score, prefix in AGGREGATE_PREFIX.items():
        if score in runs:
            out.extend(_aggregates(runs, tasks, score, prefix))
    return pd.DataFrame(out)


AGGREGATE_PREFIX = {"normalised_score": "", "normalised_expected_score": "expected_"}
"""The per-run score each block of ``aggregate.csv`` aggregates, and its metrics' prefix."""


def _aggregates(runs: pd.DataFrame, tasks: list[str], score: str, prefix: str) -> list[dict]:
    """`aggregate_table`'s rows of one normalised score, its metrics named with ``prefix``."""
    matrices = {}
    for label, group in runs.groupby("label", sort=True):
        table = group.pivot_table(index="run_seed", columns="task", values=score)
        if list(table.columns) == tasks and not table.isna().any().any():
            matrices[label] = table.to_numpy()
    out = []

    def add(label: str, metric: str, other: str, runs_: int, interval: stats.Interval) -> None:
        over = "runs" if runs_ >= stats.MIN_RUNS else stats.TOO_FEW_RUNS
        out.append({"agent": label, "metric": prefix + metric, "other": other, "tasks": len(tasks), "runs": runs_,
                    "ci_over": over, "estimate": interval.mean, "ci_low": interval.ci_low,
                    "ci_high": interval.ci_high})

    for label, scores in matrices.items():
        for metric, statistic in stats.AGGREGATES.items():
            add(label, metric, "", len(scores), stats.stratified_bootstrap(scores, statistic))
    for label, scores in matrices.items():
        for other, other_scores in matrices.items():
            if other != label:
                add(label, "p_improvement", other, min(len(scores), len(other_scores)),
                    stats.probability_of_improvement_ci(scores, other_scores))
    return out


def runs_from_curves(curves: pd.DataFrame, latents: str = "episode") -> pd.DataFrame:
    """`per_run`'s table from ``curves.csv`` (its last test block per run), for committed folders.

    ``curves.csv`` holds each block's means to 6 significant digits, so these match `per_run`
    of ``tests.csv`` to that precision.
    """
    last = last_block(curves)
    runs = last[AGENT + SETTING + ["run_seed", *metrics_of(last), "episodes"]].copy()
    runs["gamma"] = runs["gamma"].map(lambda g: "na" if pd.isna(g) or g == "na" else f"{float(g):g}")
    return _with_normalised(runs.sort_values(AGENT + SETTING + ["run_seed"]).reset_index(drop=True), latents)


def _committed_episode_intervals(summary: pd.DataFrame) -> Callable[[tuple], dict[str, stats.Interval]]:
    """`_episode_intervals` read back from a committed ``summary.csv`` (its ``episodes`` rows)."""
    summary = summary.assign(gamma=summary["gamma"].map(lambda g: "na" if pd.isna(g) or g == "na"
                                                        else f"{float(g):g}"))
    table = summary.set_index(AGENT + SETTING)

    def intervals(key: tuple) -> dict[str, stats.Interval]:
        row = table.loc[key]
        if row["ci_over"] != "episodes":
            raise ValueError(f"{key}: the committed summary has no interval over episodes; re-run the study")
        return {m: stats.Interval(row[f"{m}_mean"], row[f"{m}_ci_low"], row[f"{m}_ci_high"])
                for m in metrics if f"{m}_mean" in row}

    metrics = EPISODE_METRICS + (EXPECTED,)
    return intervals


def replay_episode_intervals(
    folder: Path, committed: Callable[[tuple], dict[str, stats.Interval]]
) -> Callable[[tuple], dict[str, stats.Interval]]:
    """`_episode_intervals` of a committed study, its deterministic reference policies re-played.

    A committed folder has no ``tests.csv``. A deterministic reference policy (an agent that
    does not learn and plays the bank once for all run seeds, `studies.agents.AgentSpec`) plays
    the bank the study ranks by again -- its final bank, else its test bank -- with the study's
    ``config.json``, and its episodes give the interval as `summarise` would. Other keys (the
    learners, random) are read from ``committed``, which also checks each replay: a mean that
    differs from the committed one is a ValueError (the code moved since the study ran).
    """
    import dataclasses

    from studies.config import StudyConfig

    folder = Path(folder)
    config = StudyConfig.from_json((folder / "config.json").read_text())
    specs = {(s.agent, s.representation, "na", s.rows, s.cols, s.scenario): s for s in config.runs()
             if _replayable(s.agent)}

    def intervals(key: tuple) -> dict[str, stats.Interval]:
        before = committed(key)
        spec = specs.get(tuple(key))
        if spec is None:
            return before
        # One run on the ranked bank, as a test bank of the same seeds, with nothing that only names
        # the study: studies sharing a setting and bank share the replay (`_replayed_intervals`).
        bank = spec.final_test_episodes or spec.test_episodes
        replayed = _replayed_intervals(dataclasses.replace(
            spec, study="replay", seeds=(0,), test_episodes=bank, final_test_episodes=0, block_episodes=0,
            budget="episodes", block_steps=0, keep_models=False))
        for metric, interval in replayed.items():
            if not math.isclose(interval.mean, before[metric].mean, rel_tol=1e-5, abs_tol=1e-9):  # 6 digits
                raise ValueError(f"{folder}: {key} re-played gives {metric} {interval.mean:.6g}, the committed "
                                 f"summary {before[metric].mean:.6g}; re-run the study")
        return replayed

    return intervals


def _replayable(agent: str) -> bool:
    """A deterministic reference policy: it does not learn and plays the bank once for all run seeds."""
    from studies.agents import AGENTS

    spec = AGENTS.get(agent)  # None for e.g. "ppo_sampled", a learner's rows played with sampled actions
    return spec is not None and not spec.learns and spec.batches_seeds


@lru_cache(maxsize=None)
def _replayed_intervals(spec: RunSpec) -> dict[str, stats.Interval]:
    """`bank_intervals` of one run of a deterministic reference policy (its test rows)."""
    from studies.agents import AGENTS

    rows = [row for row in AGENTS[spec.agent].run(spec) if row["kind"] == "test"]
    tests = pd.DataFrame(rows).assign(**{**spec.factors(), "gamma": "na"})
    return bank_intervals(episode_means(tests))


def resummarise(folder: Path) -> list[str]:
    """Rewrite a committed study's ``summary.csv`` and ``aggregate.csv`` from ``curves.csv``.

    For folders without ``tests.csv`` (it is not committed): the intervals over runs come from
    the curves' last blocks; those over episodes (deterministic policies) are read back from the
    committed summary, which computed them the way `summary_table` does (`replay_summary`
    re-derives them). ``paired.csv`` needs the episodes and is left as it is. Returns the names
    of the files written.
    """
    folder = Path(folder)
    latents = study_latents(folder)
    runs = runs_from_curves(pd.read_csv(folder / "curves.csv"), latents)
    over_episodes = _committed_episode_intervals(pd.read_csv(folder / "summary.csv"))
    for name, table in (("summary", summary_table(runs, over_episodes, latents)), ("aggregate", aggregate_table(runs))):
        atomic_write(folder / f"{name}.csv", table.to_csv(index=False, float_format="%.6g"))
    return ["summary.csv", "aggregate.csv"]


def replay_summary(folder: Path) -> list[str]:
    """Rewrite the intervals over episodes of a committed study's ``summary.csv``, re-played.

    `replay_episode_intervals` plays the deterministic reference policies again (minutes on
    10x10) and only their rows' intervals are written. Every other number stays as committed:
    `resummarise` would recompute the rows over runs from ``curves.csv``'s 6 digits, and the
    normalised score of a committed interval, which moves some in their last digit. Returns the
    names of the files written.
    """
    folder = Path(folder)
    latents = study_latents(folder)
    committed = pd.read_csv(folder / "summary.csv", keep_default_na=False, na_values=[""])
    runs = runs_from_curves(pd.read_csv(folder / "curves.csv"), latents)
    table = summary_table(runs, replay_episode_intervals(folder, _committed_episode_intervals(committed)), latents)
    same = ["agent", "representation", *SETTING, "runs", "ci_over"]
    if not table[same].equals(committed[same]):
        raise ValueError(f"{folder}: summary.csv does not hold the rows curves.csv gives; run resummarise first")
    replayed = ((table["ci_over"] == "episodes") & table["agent"].map(_replayable)).to_numpy()
    bounds = [c for c in table if c.endswith(("_ci_low", "_ci_high"))]
    committed.loc[replayed, bounds] = table.loc[replayed, bounds].to_numpy()
    atomic_write(folder / "summary.csv", committed.to_csv(index=False, float_format="%.6g"))
    return ["summary.csv"]


def summarise(folder: Path) -> None:
    """Write ``summary.csv``, ``paired.csv`` and ``aggregate.csv`` of a finished study."""
    every = load_all_tests(folder)
    tests = last_block(every)
    latents = study_latents(folder)
    runs = per_run(tests, latents)
    for name, table in (("summary", summary_table(runs, _episode_intervals(tests), latents)),
                        ("paired", paired_table(tests)),
                        ("aggregate", aggregate_table(runs)), ("curves", curves_table(every))):
        atomic_write(folder / f"{name}.csv", table.to_csv(index=False, float_format="%.6g"))


def combine(folders: Sequence[Path], out: Path, committed: bool = False,
            renames: Mapping[str, Mapping[str, str]] | None = None) -> None:
    """Write one ranking across the parts of a preset (e.g. the grids of ``compare``) into ``out``.

    Or across the parts of several presets (`studies.presets.ASSEMBLED`): an agent that two
    parts ran on the same setting is counted once (`_one_copy`).

    ``summary.csv`` stacks the parts' summaries; ``scores.csv`` holds every run's normalised
    score (for the performance profiles); ``aggregate.csv`` is `aggregate_table` over
    every setting of every part, an agent counted as one whatever representation each part
    gave it (``representation`` reads "per part" where a part ran the agent on one only, "per
    part+t" for its variant where it ran one and its ``+t`` variant, `_part_views`).
    ``committed=True`` reads every part's committed ``curves.csv``, not its ``tests.csv`` where
    that is present (`per_run_of_folder`), so a clone writes the same numbers (an assembled
    ranking: its parts' ``tests.csv`` are not committed). ``renames``: folder name -> {agent: its
    name here}, for a learner two parts run under one name with different options
    (`studies.presets.ASSEMBLED_RENAMES`).
    """
    missing = [str(f) for f in folders if not (Path(f) / "summary.csv").exists()]
    if missing:
        raise ValueError(f"combine: {', '.join(missing)} hold(s) no finished study (no summary.csv); run it first")
    out.mkdir(parents=True, exist_ok=True)
    renames = renames or {}
    unknown = set(renames) - {Path(f).name for f in folders}
    if unknown:
        raise ValueError(f"combine: renames names {', '.join(sorted(unknown))}, not among the parts")
    parts, summaries = [], []
    for folder in map(Path, folders):
        runs = per_run_of_folder(folder, committed)
        rename = renames.get(folder.name, {})
        absent = set(rename) - set(runs["agent"])
        if absent:
            raise ValueError(f"combine: renames names {', '.join(sorted(absent))}, which {folder} does not hold")
        runs = runs.replace({"agent": rename})
        parts.append(runs.assign(representation=_part_views(runs)))
        summaries.append(pd.read_csv(folder / "summary.csv").replace({"agent": rename}))
    runs = _one_copy(pd.concat(parts, ignore_index=True), AGENT + SETTING + ["run_seed"], folders)
    summary = _one_copy(pd.concat(summaries, ignore_index=True), AGENT + SETTING, folders)
    for name, table in (("summary", summary), ("aggregate", aggregate_table(runs)),
                        (COMBINED_RUNS[:-4], runs)):
        atomic_write(out / f"{name}.csv", table.to_csv(index=False, float_format="%.6g"))


def _part_views(runs: pd.DataFrame) -> pd.Series:
    """Each run's representation as a ranking across parts names it.

    ``per part`` where the part ran the agent on one, or on one and its variants (``ego_0`` and
    ``ego_0+t``: ``per part`` and ``per part+t``), so that an agent each part gives its grid's
    view is one agent across the grids; else the representation's own name.
    """
    views = runs["representation"].copy()
    for _, mine in runs.groupby("agent")["representation"]:
        names = set(mine)
        base = min(names, key=len)
        if all(v == base or v.startswith(f"{base}+") for v in names):
            views[mine.index] = "per part" + mine.str.slice(len(base))
    return views


def _one_copy(table: pd.DataFrame, keys: list[str], folders: Sequence[Path]) -> pd.DataFrame:
    """``table`` with one row per ``keys``; a ValueError where two of ``folders`` disagree on one.

    Parts of different presets can hold the same agent on the same setting (a reference policy
    beside each part's learners, on the same bank): their rows are the same, and counting them
    once keeps every agent's weight in the ranking equal.
    """
    copies = table[table.duplicated(keys, keep=False)]
    differ = copies.drop_duplicates()
    differ = differ[differ.duplicated(keys, keep=False)]
    if len(differ):
        first = differ.iloc[0]
        raise ValueError(f"combine: the parts {', '.join(map(str, folders))} hold different rows of "
                         f"{', '.join(f'{k}={first[k]}' for k in keys)}; run them with the same code and config")
    return table.drop_duplicates(keys, ignore_index=True)


def per_run_of_folder(folder: Path, committed: bool = False) -> pd.DataFrame:
    """`per_run` of a study folder: from ``tests.csv``, else from ``curves.csv``.

    ``tests.csv`` is not committed; ``committed=True`` reads ``curves.csv`` (its 6 digits) even
    where a study left one.
    """
    folder = Path(folder)
    latents = study_latents(folder)
    if not committed and (folder / "tests.csv").exists():
        return per_run(last_block(load_all_tests(folder)), latents)
    return runs_from_curves(pd.read_csv(folder / "curves.csv"), latents)
