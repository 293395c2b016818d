"""Every figure of a study, drawn from its CSVs with matplotlib.

The plot functions are pure: they take a DataFrame (and an optional ``ax`` or axes), draw and
return the axes; only `draw_study`, `draw_combined` and `animate_episode` write files, under
``<study>/figures/``. Colours live in one place, `style`: one hue per agent in every figure,
a shade and marker per representation, a line style per gamma.

Figures of a study folder:

- ``curves_steps.png`` / ``curves_normalised.png``: test return (and normalised score) against
  learning env steps, a facet per grid x scenario, mean over runs at aligned x with a 95%
  bootstrap band (runs drawn one by one below 5 runs), with the reference policies,
  report-at-once, the information ceiling and the abort level as labelled horizontal lines;
  ``curves_episodes.png`` the same against learning episodes where the thesis learners learn a
  number of episodes (the thesis's protocol); in a study with an env-step budget,
  ``curves_steps_late.png`` (and ``curves_expected_late.png``) draw the second half of learning
  again on its own axis where early tests stretch a panel's axis more than `LATE_ZOOM` times;
- ``aggregate.png``: rliable's interval estimates (median, IQM, mean, optimality gap) of
  normalised scores across the study's settings; ``profiles.png``: performance profiles;
  ``improvement.png``: probability of improvement of the best learner over every other agent;
  over one setting ``aggregate.png`` has one panel, the mean; where the rows carry the
  expected return given the readings, ``curves_expected.png`` and ``aggregate_expected.png``,
  ``profiles_expected.png`` and ``improvement_expected.png`` draw it the same way;
- ``episode.png``: one test episode of the best learner (belief on an absolute scale, path,
  senses, leak and declared cell, caption); ``gallery.png``: a correct, a wrong and the
  longest recorded learner episode (seek-and-sense's where no learner's is correct or wrong).
"""

from __future__ import annotations

import json
import textwrap
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import matplotlib

matplotlib.use("Agg")  # figures are files; no display is needed or assumed

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib import patheffects  # noqa: E402
from matplotlib.colors import to_rgb  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from matplotlib.ticker import FuncFormatter, MaxNLocator  # noqa: E402
from matplotlib.transforms import blended_transform_factory  # noqa: E402

from leak_env.files import writing  # noqa: E402
from studies import stats  # noqa: E402

CURVE = ["agent", "representation", "gamma"]
SETTING = ["rows", "cols", "scenario"]


def find_results(start: str | Path | None = None) -> Path:
    """The nearest ``results/`` folder in ``start`` (the working directory) or a folder above it.

    The notebooks run from ``studies/notebooks/`` or the repository root; outside the repository
    there is none, and the search ends at the filesystem root with an error saying so.
    """
    here = (Path.cwd() if start is None else Path(start)).resolve()
    for folder in (here, *here.parents):
        if (folder / "results").is_dir():
            return folder / "results"
    raise FileNotFoundError(f"there is no results/ folder in {here} or any folder above it; run the notebook "
                            "from inside the repository or set RESULTS in its parameters cell to a results folder")


# --- one colour per agent, everywhere ------------------------------------------------------

AGENT_COLOURS: dict[str, str] = {
    "linear_q": "#1f77b4", "tabular_q": "#17becf",
    "dqn": "#d62728", "qrdqn": "#ff7f0e", "ppo": "#2ca02c", "ppo_sampled": "#98df8a",
    "recurrent_ppo": "#9467bd", "recurrent_ppo_sampled": "#c5b0d5",
    "ppo_bc": "#393b79", "ppo_bc_sampled": "#9c9ede",
    "report_at_once": "#7f7f7f", "random": "#c7c7c7", "wait": "#bcbd22", "seek": "#8c564b",
    "centre": "#e377c2", "infotaxis": "#000000",
    "seek_tuned": "#d6616b", "centre_tuned": "#ad494a", "wait_tuned": "#8ca252", "infotaxis_tuned": "#5254a3",
    "ppo_scale": "#006d2c", "ppo_scale_sampled": "#74c476",
}
"""Agent -> its colour in every figure (agents not listed get a fixed colour from their name)."""
_SPARE = ("#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173", "#3182bd", "#e6550d", "#31a354")
REPRESENTATIONS = ("belief_state", "prob", "entropy", "ego_full", "ego_0", "ego_1", "ego_2", "ego_5",
                   "bins_2", "bins_3", "bins_4", "bins_5", "bins_10")
"""Fixed order giving each representation its marker."""
_SHADE = {"belief_state": 0.0, "ego_0": 0.0, "ego_1": -0.3, "ego_2": 0.3, "ego_5": -0.55, "ego_full": 0.5,
          "prob": -0.15, "entropy": 0.15, "bins_2": 0.0, "bins_3": -0.3, "bins_4": 0.3, "bins_5": -0.55,
          "bins_10": 0.5}
"""Representation -> shade of its agent's hue (< 0 towards black, > 0 towards white): the
representations one study sets side by side differ."""
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def agent_colour(agent: str) -> tuple[float, float, float]:
    """The colour of ``agent`` (a ``_sampled`` PPO variant has its own)."""
    if agent in AGENT_COLOURS:
        return to_rgb(AGENT_COLOURS[agent])
    return to_rgb(_SPARE[zlib.crc32(agent.encode()) % len(_SPARE)])


def style(agent: str, representation: str = "belief_state", gamma: object = "na") -> dict:
    """Line keywords of one curve.

    The agent's hue, shaded and marked by representation, dashed for a discounted learner
    (gamma < 1), dotted for a ``_sampled`` policy (dash-dotted if discounted too): the
    darkest shade (``ego_5``) leaves a greedy policy's hue and its sampled variant's hard to
    tell apart, their line styles do not.
    """
    index = REPRESENTATIONS.index(representation) if representation in REPRESENTATIONS else (
        zlib.crc32(str(representation).encode()) % 40)
    base = np.array(agent_colour(agent))
    shade = _SHADE.get(representation, 0.0)
    colour = base + (1.0 - base) * shade if shade > 0 else base * (1.0 + shade)
    discounted = gamma not in ("na", None) and not pd.isna(gamma) and float(gamma) < 1.0
    return {"color": tuple(float(c) for c in colour), "marker": _MARKERS[index % len(_MARKERS)],
            "linestyle": {(False, False): "-", (True, False): "--", (False, True): ":", (True, True): "-."}[
                (discounted, agent.endswith("_sampled"))]}


def label(agent: str, representation: str = "belief_state", gamma: object = "na") -> str:
    """Legend text of a curve: ``linear_q ego_2, γ=1``; a reference policy by its name."""
    rep = "" if representation in ("belief_state", "", "per part") or pd.isna(representation) else f" {representation}"
    gam = "" if gamma in ("na", None, "") or pd.isna(gamma) else f", γ={float(gamma):g}"
    return f"{agent}{rep}{gam}"


def _split(key: str) -> tuple[str, str, str]:
    """``agent/representation/gamma`` of ``aggregate.csv`` -> its three parts."""
    agent, representation, gamma = (key.split("/") + ["", ""])[:3]
    return agent, representation, gamma


# --- learning curves -----------------------------------------------------------------------

def aligned_curves(curves: pd.DataFrame, x: str = "learning_steps", y: str = "mean_return",
                   n_boot: int = 1000, seed: int = 0) -> pd.DataFrame:
    """Per curve (agent x setting), the mean over runs at x shared by every run, with a band.

    Each run's test points are interpolated linearly onto the union of all runs' x, kept where
    every run has data (no extrapolation), so the mean and the band exist at every x. The band
    is a 95% percentile bootstrap over runs (whole runs resampled); NaN below `stats.MIN_RUNS`.
    Returns columns ``CURVE + SETTING + [x, "mean", "ci_low", "ci_high", "runs"]``.
    """
    out = []
    rng = np.random.default_rng(seed)
    for key, group in curves.groupby(CURVE + SETTING, sort=True, dropna=False):
        runs = [r.sort_values(x) for _, r in group.groupby("run_seed")]
        lo, hi = max(r[x].min() for r in runs), min(r[x].max() for r in runs)
        grid = np.unique(np.concatenate([r[x].to_numpy(float) for r in runs]))
        grid = grid[(grid >= lo) & (grid <= hi)]
        values = np.array([np.interp(grid, r[x].to_numpy(float), r[y].to_numpy(float)) for r in runs])
        mean = values.mean(axis=0)
        if len(runs) >= stats.MIN_RUNS:
            boots = values[rng.integers(0, len(runs), size=(n_boot, len(runs)))].mean(axis=1)
            low, high = np.quantile(boots, [0.025, 0.975], axis=0)
        else:
            low = high = np.full_like(mean, np.nan)
        out.append(pd.DataFrame({**dict(zip(CURVE + SETTING, key, strict=True)), x: grid, "mean": mean,
                                 "ci_low": low, "ci_high": high, "runs": len(runs)}))
    return pd.concat(out, ignore_index=True) if out else pd.DataFrame(columns=[*CURVE, *SETTING, x, "mean"])


def learning_curves(curves: pd.DataFrame, levels: pd.DataFrame | None = None, x: str = "learning_steps",
                    y: str = "mean_return", ax: plt.Axes | None = None, start: float | None = None) -> plt.Axes:
    """One setting's learning curves (thesis Figs. 21-30) with its reference levels.

    Args:
        curves: rows of ``curves.csv`` of learners in one setting: a test-block mean per run.
        levels: horizontal lines, columns ``label``, ``kind`` (``reference``, ``report_at_once``,
            ``ceiling``, ``abort``) and ``y``'s column (`reference_levels`).
        x: ``learning_steps`` or ``learning_episodes``.
        y: ``mean_return`` or ``normalised_score``.
        ax: where to draw.
        start: draw only the test points at ``x`` from ``start`` on (the y axis then spans what
            the curves reach there), e.g. the second half of learning; None: every point.
    """
    ax = ax or plt.gca()
    aligned = aligned_curves(curves, x, y)
    if start is not None:
        aligned = aligned[aligned[x] >= start]
        curves = curves[curves[x] >= start]
    floor = _abort_level(levels, y)
    aborting = []  # (key, name, colour) of curves at the abort level at every test: every episode aborted
    for _, curve in aligned.groupby(CURVE, sort=True):
        first = curve.iloc[0]
        kw = style(first["agent"], first["representation"], first["gamma"])
        name = label(first["agent"], first["representation"], first["gamma"])
        if floor is not None and np.isclose(curve["mean"], floor).all():
            aborting.append((tuple(first[CURVE]), name, kw["color"]))
        few = first["runs"] < stats.MIN_RUNS
        ax.plot(curve[x], curve["mean"], color=kw["color"], ls=kw["linestyle"], marker=kw["marker"],
                markersize=3.5, markevery=max(1, len(curve) // 8), lw=1.6,
                label=name + (f" ({first['runs']} runs: each shown)" if few else ""))
        if few:
            part = curves[(curves[CURVE] == first[CURVE]).all(axis=1)]
            for _, run in part.groupby("run_seed"):
                run = run.sort_values(x)
                ax.plot(run[x], run[y], color=kw["color"], ls=kw["linestyle"], lw=0.7, alpha=0.45)
        else:
            ax.fill_between(curve[x], curve["ci_low"], curve["ci_high"], color=kw["color"], alpha=0.2, lw=0)
    if levels is not None:
        # A curve that never leaves the abort level would stretch the axis to it and squash every
        # other curve into the top of the panel: it is written at the bottom edge instead, above
        # the abort level's own note there.
        keys = [key for key, _, _ in aborting]
        shown = aligned[~aligned[CURVE].apply(tuple, axis=1).isin(keys)] if aborting else aligned
        limits = _focus(shown if len(shown) else aligned, levels, y, ax)
        _draw_levels(levels, y, ax, limits)
        value = "" if floor is None else f"{floor:,.0f}" if y != "normalised_score" else f"{floor:.2f}"
        for i, (_, name, colour) in enumerate(aborting if aborting and floor < limits[0] else []):
            ax.annotate(f"{name}: {value} at every test (aborts) ↓", (0.01, 0.0), xycoords="axes fraction",
                        xytext=(0, 11 + 9 * i), textcoords="offset points", fontsize="x-small", color=colour,
                        ha="left", va="bottom", zorder=5,
                        bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.75})
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.xaxis.set_major_formatter(FuncFormatter(_steps_text))
    ax.set_xlabel("learning env steps" if x == "learning_steps" else "learning episodes")
    ax.set_ylabel({"mean_return": "mean test return", "mean_expected_return": "mean expected test return"}.get(
        y, "normalised score (0 report at once, 1 ceiling)"))
    return ax


def _steps_text(value: float, _position: object = None) -> str:
    """An axis tick of env steps or episodes: 25.6k, 2.5M."""
    if abs(value) >= 1_000_000:
        return f"{value / 1_000_000:g}M"
    return f"{value / 1000:g}k" if abs(value) >= 1000 else f"{value:g}"


_LEVEL_STYLE = {"report_at_once": ("#555555", ":"), "ceiling": ("#555555", "--"), "abort": ("#aa0000", "-.")}
_LEVEL_TEXT = {"report_at_once": "report at once", "ceiling": "information ceiling", "abort": "abort (never reports)"}
_REFERENCE_DASHES = ((0, (1, 1.5)), (0, (5, 2)), (0, (5, 1.5, 1, 1.5)), (0, (2, 1)), (0, (8, 2, 2, 2)),
                     (0, (3, 1, 1, 1, 1, 1)))
"""Dash patterns of the reference policies' lines, one per policy (in name order), besides its colour."""


def _abort_level(levels: pd.DataFrame | None, y: str) -> float | None:
    """The abort's level in ``y`` (the lowest return there is), or None without levels."""
    if levels is None or not (levels["kind"] == "abort").any():
        return None
    return float(levels.loc[levels["kind"] == "abort", y].iloc[0])


def _focus(aligned: pd.DataFrame, levels: pd.DataFrame, y: str, ax: plt.Axes) -> tuple[float, float]:
    """Limit ``ax``'s y axis to what the curves (with their bands) and the reference policies span.

    The fixed levels (report at once, the ceiling, the abort) widen it only where they lie close to
    that span (within a third of it): an abort at -3,000 would squash every curve into the top
    tenth. Returns the limits; `_draw_levels` marks the levels outside them at the edge.
    """
    values = [aligned["ci_low"].min(), aligned["ci_high"].max(), aligned["mean"].min(), aligned["mean"].max(),
              *levels.loc[levels["kind"] == "reference", y]]
    values = [v for v in values if pd.notna(v)]
    low, high = min(values), max(values)
    span = max(high - low, 1e-9)
    for value in levels.loc[levels["kind"] != "reference", y]:
        if low - span / 3 <= value <= high + span / 3:
            low, high = min(low, value), max(high, value)
    pad = 0.06 * max(high - low, 1e-9)
    ax.set_ylim(low - pad, high + pad)
    return low - pad, high + pad


def _draw_levels(levels: pd.DataFrame, y: str, ax: plt.Axes, limits: tuple[float, float] | None = None) -> None:
    """Reference policies as lines of their own colour and dash (in the legend); the fixed levels labelled.

    A fixed level outside ``limits`` (the axis `_focus` chose) is written at that edge with an
    arrow instead of drawn.
    """
    text = blended_transform_factory(ax.transAxes, ax.transData)
    names = sorted(levels.loc[levels["kind"] == "reference", "label"].unique())
    stacked = {True: 0, False: 0}  # labels written at the top and bottom edges so far
    for _, level in levels.iterrows():
        if level["kind"] == "reference":
            ax.axhline(level[y], color=agent_colour(level["label"]), lw=1.3,
                       ls=_REFERENCE_DASHES[names.index(level["label"]) % len(_REFERENCE_DASHES)],
                       label=f"{level['label']} (reference)")
        elif limits is not None and not limits[0] <= level[y] <= limits[1]:
            colour, _ = _LEVEL_STYLE[level["kind"]]
            value = f"{level[y]:,.0f}" if y != "normalised_score" else f"{level[y]:.2f}"
            above = level[y] > limits[1]
            shift = 2 + 9 * stacked[above]  # one above the other, not on top of each other
            stacked[above] += 1
            ax.annotate(f"{_LEVEL_TEXT[level['kind']]} {value} {'↑ (above)' if above else '↓ (below)'}",
                        (0.99, 1.0 if above else 0.0), xycoords="axes fraction",
                        xytext=(0, -shift if above else shift),
                        textcoords="offset points", fontsize="x-small", color=colour, ha="right",
                        va="top" if above else "bottom", zorder=5,
                        bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.75})
        else:
            colour, ls = _LEVEL_STYLE[level["kind"]]
            ax.axhline(level[y], color=colour, ls=ls, lw=1.0)
            value = f"{level[y]:,.0f}" if y != "normalised_score" else f"{level[y]:.2f}"
            # The ceiling is the highest return there is, the abort the lowest, and report at once
            # lies close below the ceiling on the larger grids: the ceiling's label goes above its
            # line, the others below theirs, so that no two overlap; a light box keeps each
            # readable where a curve crosses it.
            below = level["kind"] != "ceiling"
            ax.annotate(f"{_LEVEL_TEXT[level['kind']]} {value}", (0.01, level[y]), xycoords=text,
                        xytext=(0, -2 if below else 1), textcoords="offset points", fontsize="x-small",
                        color=colour, va="top" if below else "bottom", ha="left", zorder=5,
                        bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.75})


def reference_levels(summary: pd.DataFrame, max_steps: int, latents: str = "episode") -> pd.DataFrame:
    """Per setting: each reference policy's mean test return, report-at-once, ceiling and abort.

    Columns ``SETTING + [label, kind, mean_return, normalised_score]``, and ``mean_expected_return``
    where the summary has it. Report at once is its measured mean where the study ran it (the
    bank's, as the tables give it), else its expectation ``-1000 (1 - 1/N)``; the ceiling and the
    abort are bounds of the model. The ceiling is drawn where the tables print it (`ceiling_bound`:
    exact up to 3x3, else 200,000 Monte Carlo worlds); scores stay normalised by `ceiling_return`.
    """
    from studies.summary import EXPECTED, ceiling_bound, ceiling_return, report_at_once_return

    metrics = ["mean_return"] + ([EXPECTED] if f"{EXPECTED}_mean" in summary else [])
    out = []
    refs = summary[summary["gamma"].astype(str).isin(["na", "nan"])]
    for key in summary[SETTING].drop_duplicates().sort_values(SETTING).itertuples(index=False):
        rows, cols, _ = key
        low, high = report_at_once_return(rows, cols), ceiling_return(rows, cols, latents)
        found = refs[(refs[SETTING] == pd.Series(key, index=SETTING)).all(axis=1)]
        entries = [(r["agent"], "reference", {m: r[f"{m}_mean"] for m in metrics}) for _, r in found.iterrows()
                   if r["agent"] != "report_at_once"]
        at_once = found[found["agent"] == "report_at_once"]
        entries += [("report at once", "report_at_once",
                     {m: (at_once.iloc[0][f"{m}_mean"] if len(at_once) else low) for m in metrics}),
                    ("ceiling", "ceiling", dict.fromkeys(metrics, ceiling_bound(rows, cols, latents)[0])),
                    ("abort", "abort", dict.fromkeys(metrics, -1.0 * max_steps - 2000.0))]  # max_steps -1s, -2000
        for name, kind, values in entries:
            out.append({**dict(zip(SETTING, key, strict=True)), "label": name, "kind": kind, **values,
                        "normalised_score": float(stats.normalised_score(values["mean_return"], low, high))})
    return pd.DataFrame(out)


def curve_grid(curves: pd.DataFrame, levels: pd.DataFrame | None = None, x: str = "learning_steps",
               y: str = "mean_return", axes: np.ndarray | None = None, late: bool = False) -> np.ndarray:
    """`learning_curves` in a facet grid: a row per grid, a column per scenario.

    One grid with more than three scenarios wraps them, three to a row. ``axes`` (2-D) is made
    when not given; returns it. ``late``: each panel from half its last test point's ``x`` on
    (`learning_curves`' ``start``), where the plateau is read.
    """
    grids = sorted({(int(r), int(c)) for r, c in zip(curves["rows"], curves["cols"], strict=True)})
    scenarios = sorted(curves["scenario"].unique())
    panels = [(g, s) for g in grids for s in scenarios]
    shape = (len(grids), len(scenarios)) if len(grids) > 1 or len(scenarios) <= 3 else (-(-len(scenarios) // 3), 3)
    if axes is None:
        _, axes = plt.subplots(*shape, squeeze=False, sharex=False, layout="constrained",
                               figsize=(4.2 * shape[1] + 3.2, 3.3 * shape[0] + 0.5))
    for n, ((rows, cols), scenario) in enumerate(panels):
        i, j = divmod(n, axes.shape[1])
        ax = axes[i, j]
        part = curves[(curves["rows"] == rows) & (curves["cols"] == cols) & (curves["scenario"] == scenario)]
        lv = None if levels is None else levels[(levels["rows"] == rows) & (levels["cols"] == cols)
                                                 & (levels["scenario"] == scenario)]
        if part.empty:
            ax.set_axis_off()
            continue
        learning_curves(part, lv, x, y, ax, start=part[x].max() / 2 if late else None)
        ax.set_title(f"{rows}x{cols}, {scenario}" + (", second half of learning" if late else ""), fontsize="medium")
        if j:
            ax.set_ylabel("")
    for ax in axes.ravel()[len(panels):]:
        ax.set_axis_off()
    handles: dict[str, object] = {}
    for ax in axes.ravel():
        for handle, text in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(text, handle)
    if handles:
        axes[0, -1].figure.legend(handles.values(), handles.keys(), loc="outside right upper", fontsize="small",
                                  frameon=False)
    return axes


# --- aggregates across settings (rliable's figures) ----------------------------------------

_METRIC_TITLE = {"median": "Median", "iqm": "IQM", "mean": "Mean", "optimality_gap": "Optimality gap"}


def interval_estimates(aggregate: pd.DataFrame, axes: Sequence[plt.Axes] | None = None,
                       prefix: str = "") -> Sequence[plt.Axes]:
    """The interval-estimate figure of rliable: per metric, each agent's estimate and 95% interval.

    ``aggregate`` is ``aggregate.csv``; ``prefix`` picks its metrics (``"expected_"``: those of
    the normalised expected return). Agents are ordered by IQM, best on top. An agent with
    fewer than 5 runs shows its estimate alone (hollow marker, "runs < 5"). Over one setting
    the figure has one panel, the mean over runs: the median and IQM of a handful of runs of
    one setting add no view of their own, and the optimality gap is one minus the mean where no
    run passes the ceiling.
    """
    frame = aggregate[aggregate["other"].fillna("") == ""]
    frame = frame[frame["metric"].isin([prefix + m for m in stats.AGGREGATES])]
    frame = frame.assign(metric=frame["metric"].str[len(prefix):])
    if frame.empty:
        raise ValueError(f"aggregate has no metric named {prefix}median, {prefix}iqm, ...; "
                         f"its metrics are {sorted(set(aggregate['metric']))}")
    order = frame[frame["metric"] == "iqm"].sort_values("estimate")["agent"].tolist()
    # Scores of agents that abort run to -15 and would squash the axis where the others differ:
    # the axis stops at -1 and such an agent gets an arrow with its value.
    floor = -1.0
    metrics = ["mean"] if int(frame["tasks"].iloc[0]) == 1 else list(stats.AGGREGATES)
    if axes is None:
        _, axes = plt.subplots(1, len(metrics), sharey=True, squeeze=False,
                               figsize=(3.2 * max(len(metrics), 2), 0.35 * len(order) + 1.6))
        axes = list(axes[0])
    for ax, metric in zip(axes, metrics, strict=True):
        part = frame[frame["metric"] == metric].set_index("agent").reindex(order)
        gap = metric == "optimality_gap"
        for i, (key, row) in enumerate(part.iterrows()):
            colour = style(*_split(key))["color"]
            off = row["estimate"] > 1 - floor if gap else row["estimate"] < floor
            if off:
                edge = 1 - floor if gap else floor
                ax.plot(edge, i, marker=">" if gap else "<", color=colour, ms=9, ls="none")
                ax.text(edge + (-0.12 if gap else 0.12), i, f"{row['estimate']:.2f}", va="center",
                        ha="right" if gap else "left", fontsize="x-small")
            elif np.isfinite(row["ci_low"]):
                ax.barh(i, row["ci_high"] - row["ci_low"], left=row["ci_low"], height=0.6, color=colour, alpha=0.75)
                ax.plot([row["estimate"]] * 2, [i - 0.3, i + 0.3], color="black", lw=1.5)
            else:
                ax.plot(row["estimate"], i, marker="o", mfc="white", mec=colour, mew=1.8, ls="none")
        # The axis spans the estimates and intervals drawn (an agent beyond the floor has its arrow).
        drawn = part[["estimate", "ci_low", "ci_high"]].to_numpy(dtype=float).ravel()
        drawn = drawn[np.isfinite(drawn)]
        drawn = np.clip(drawn, *((-0.0, 1 - floor) if gap else (floor, 1.0)))
        pad = 0.05 * max(float(np.ptp(drawn)), 0.1)
        ax.set_xlim(float(drawn.min()) - pad, float(drawn.max()) + pad)
        ax.set_title(_METRIC_TITLE[metric] + (" over runs (one setting)" if len(metrics) == 1 else ""))
        ax.set_xlabel("normalised score" if metric != "optimality_gap" else "gap to the ceiling (lower is better)")
        ax.axvline(0.0 if metric != "optimality_gap" else 1.0, color="grey", lw=0.8, ls=":")
        ax.set_yticks(range(len(order)), [label(*_split(k)) + ("" if frame[(frame.agent == k)]["ci_over"].iloc[0]
                                                               == "runs" else " (runs < 5)") for k in order])
    return axes


def performance_profiles(runs: pd.DataFrame, ax: plt.Axes | None = None,
                         thresholds: np.ndarray | None = None, score: str = "normalised_score") -> plt.Axes:
    """Fraction of runs (over every setting) whose normalised score exceeds tau, with 95% bands.

    ``runs`` holds one row per run and setting with ``score`` (`studies.summary.per_run`:
    ``normalised_score``, or ``normalised_expected_score``). Only agents with every setting and
    seed enter, as in ``aggregate.csv``.
    """
    ax = ax or plt.gca()
    tau = np.linspace(-0.5, 1.0, 151) if thresholds is None else np.asarray(thresholds)
    frame = runs.assign(task=runs[SETTING].astype(str).agg("-".join, axis=1))
    tasks = sorted(frame["task"].unique())
    for key, group in frame.groupby(CURVE, sort=True):
        table = group.pivot_table(index="run_seed", columns="task", values=score)
        if list(table.columns) != tasks or table.isna().any().any():
            continue
        fraction, low, high = stats.performance_profile(table.to_numpy(), tau)
        kw = style(*key)
        ax.plot(tau, fraction, color=kw["color"], ls=kw["linestyle"], lw=1.6,
                label=label(*key) + ("" if np.isfinite(low).all() else " (runs < 5)"))
        if np.isfinite(low).all():
            ax.fill_between(tau, low, high, color=kw["color"], alpha=0.2, lw=0)
    ax.axvline(0.0, color="grey", lw=0.8, ls=":")
    ax.axvline(1.0, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("normalised score tau (0 report at once, 1 information ceiling)")
    ax.set_ylabel("fraction of runs with score > tau")
    ax.set_ylim(-0.02, 1.02)
    _legend_outside(ax)
    return ax


def improvement_probabilities(aggregate: pd.DataFrame, ax: plt.Axes | None = None,
                              agent: str | None = None, prefix: str = "") -> plt.Axes:
    """P(``agent`` > each other agent) with 95% intervals, from ``aggregate.csv``.

    ``agent`` defaults to the learner (gamma given) with the best IQM, else the best agent;
    ``prefix`` picks the metrics as in `interval_estimates`.
    """
    ax = ax or plt.gca()
    iqm = aggregate[aggregate["metric"] == prefix + "iqm"].sort_values("estimate", ascending=False)
    if agent is None:
        learners = iqm[~iqm["agent"].str.endswith("/na")]
        agent = (learners if len(learners) else iqm)["agent"].iloc[0]
    pairs = aggregate[(aggregate["metric"] == prefix + "p_improvement") & (aggregate["agent"] == agent)]
    pairs = pairs.set_index("other").reindex([a for a in iqm["agent"] if a != agent]).dropna(subset=["estimate"])
    for i, (other, row) in enumerate(pairs.iloc[::-1].iterrows()):
        colour = style(*_split(other))["color"]
        if np.isfinite(row["ci_low"]):
            ax.barh(i, row["ci_high"] - row["ci_low"], left=row["ci_low"], height=0.6, color=colour, alpha=0.75)
            ax.plot([row["estimate"]] * 2, [i - 0.3, i + 0.3], color="black", lw=1.5)
        else:
            ax.plot(row["estimate"], i, marker="o", mfc="white", mec=colour, mew=1.8, ls="none")
    ax.set_yticks(range(len(pairs)), [label(*_split(o)) for o in pairs.index[::-1]])
    ax.axvline(0.5, color="grey", lw=0.8, ls=":")
    ax.set_xlim(-0.02, 1.02)
    ax.set_xlabel(f"P({label(*_split(agent))} > Y)")
    ax.set_ylabel("Y")
    return ax


def _legend_outside(ax: plt.Axes) -> None:
    """The legend right of the axes, where it hides no data."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False)


# --- episodes ------------------------------------------------------------------------------

class EpisodeTrace(NamedTuple):
    """One replayed episode, step by step (T actions)."""

    beliefs: np.ndarray  # (T + 1, rows, cols) float64: leak belief after each step (0: at reset)
    positions: np.ndarray  # (T + 1, 2) int: helicopter cell after each step
    actions: np.ndarray  # (T,) int: the actions taken
    leak: tuple[int, int]
    declared: tuple[int, int] | None
    outcome: str
    total: float


def replay(env_kwargs: dict, seed: int, actions: Sequence[int]) -> EpisodeTrace:
    """The episode of ``seed`` played by ``actions`` (the seed and actions are the whole episode).

    `LeakDetectionEnv`'s episode, stepped through `leak_env.core` on its batch of one: the same
    serial kernels as the env's `reset` and `step` (`core.reset`'s and `core.step`'s small-batch
    path), which the study's runs have compiled, where the env's own single-step kernels would
    be compiled afresh in a cold cache (7 s of a newcomer's first figures, docs/performance.md).
    """
    from leak_env import LeakDetectionEnv, core
    from leak_env.env import check_action, end_info

    env = LeakDetectionEnv(**env_kwargs)
    tables, state = env.tables, env.state
    state.root_key[0], state.episode[0] = core.root_key(seed), 0  # as `LeakDetectionEnv.reset(seed=seed)`
    core.reset(tables, state, np.ones(1, np.bool_))
    shape = (env.rows, env.cols)
    beliefs, positions, taken, total = [state.belief[0].reshape(shape).copy()], [tuple(state.pos[0])], [], 0.0
    for action in actions:
        total += float(core.step(tables, state, np.array([check_action(int(action))], np.int64))[0])
        beliefs.append(state.belief[0].reshape(shape).copy())
        positions.append(tuple(state.pos[0]))
        taken.append(int(action))
        if state.outcome[0] != 0:
            break
    end = end_info(tables, state, 0) if state.outcome[0] != 0 else {}
    return EpisodeTrace(np.array(beliefs), np.array(positions), np.array(taken, int),
                        tuple(end.get("leak", (-1, -1))), end.get("declared"), end.get("outcome", "running"), total)


def episode_picture(trace: EpisodeTrace, caption: str = "", step: int | None = None, ax: plt.Axes | None = None,
                    colorbar: bool = True) -> plt.Axes:
    """The belief after ``step`` (default: the end) on a [0, 1] scale, with the path so far.

    Start (circle) and current cell (square) of the helicopter's path, each sensing cell with
    its count of senses, and at the end the leak (red frame) and the declared cell (dashed
    cyan, inside: both show when they coincide). ``caption`` goes under the axes.
    """
    ax = ax or plt.gca()
    t = len(trace.actions) if step is None else int(step)
    belief = trace.beliefs[t]
    rows, cols = belief.shape
    image = ax.imshow(belief, cmap="viridis", vmin=0.0, vmax=1.0, origin="upper")
    if colorbar:
        ax.figure.colorbar(image, ax=ax, fraction=0.046, pad=0.04, label="leak belief")
    path = trace.positions[: t + 1]
    ax.plot(path[:, 1], path[:, 0], color="white", lw=1.5, alpha=0.9)
    ax.plot(*path[0][::-1], marker="o", ms=10, mfc="none", mec="white", mew=2.5, ls="none", label="start",
            path_effects=[patheffects.withStroke(linewidth=4, foreground="black")])
    ax.plot(*path[-1][::-1], marker="s", ms=8, mfc="white", mec="black", ls="none", label="helicopter")
    senses = trace.actions[:t] == 4
    if senses.any():
        cells, counts = np.unique(trace.positions[1 : t + 1][senses], axis=0, return_counts=True)
        ax.plot(cells[:, 1], cells[:, 0] + 0.3, marker="^", ms=6, color="orange", ls="none", label="sensed")
        for (y, x), n in zip(cells, counts, strict=True):
            ax.text(x + 0.12, y + 0.33, f"{n}", color="orange", fontsize="x-small", va="center")
    if t == len(trace.actions) and trace.outcome != "running":
        ly, lx = trace.leak
        ax.add_patch(Rectangle((lx - 0.5, ly - 0.5), 1, 1, fill=False, ec="red", lw=3, label="leak"))
        if trace.declared is not None:
            dy, dx = trace.declared
            ax.add_patch(Rectangle((dx - 0.36, dy - 0.36), 0.72, 0.72, fill=False, ec="cyan", lw=2, ls="--",
                                   label="declared"))
    ax.set_xticks(range(cols))
    ax.set_yticks(range(rows))
    ax.set_xlim(-0.5, cols - 0.5)
    ax.set_ylim(rows - 0.5, -0.5)
    ax.legend(fontsize="x-small", loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=5, frameon=False,
              handlelength=1.2, columnspacing=0.8)
    if caption:  # wrapped to the axes' width, so that side-by-side captions do not overlap
        ax.set_title("\n".join(textwrap.fill(line, 52) for line in caption.split("\n")), fontsize="small")
    return ax


def episode_caption(trace: EpisodeTrace, who: str, seed: int) -> str:
    """Agent and budget (``who``), the episode's seed, outcome, return and steps."""
    return f"{who}\ntest episode {seed}: {trace.outcome}, return {trace.total:.0f}, {len(trace.actions)} steps"


def episode_gallery(traces: Sequence[tuple[EpisodeTrace, str]], axes: Sequence[plt.Axes] | None = None):
    """`episode_picture` of each (trace, caption) side by side; returns the axes."""
    if axes is None:
        _, axes = plt.subplots(1, len(traces), figsize=(4.3 * len(traces), 4.8), squeeze=False)
        axes = axes[0]
    for (trace, caption), ax in zip(traces, axes, strict=True):
        episode_picture(trace, caption, ax=ax, colorbar=ax is axes[-1])
    return axes


def animate_episode(trace: EpisodeTrace, path: Path, caption: str = "", fps: int = 4, max_frames: int = 300) -> int:
    """Write a GIF of the episode, a frame per step (the belief evolving, the helicopter moving).

    Episodes longer than ``max_frames`` steps show evenly spaced steps (first and last kept).
    Returns the number of frames written.
    """
    import imageio.v2 as imageio

    steps = np.unique(np.linspace(0, len(trace.actions), min(len(trace.actions) + 1, max_frames)).round().astype(int))
    frames = []
    for t in steps:
        fig, ax = plt.subplots(figsize=(4.6, 4.8))
        episode_picture(trace, f"{caption}\nstep {t} of {len(trace.actions)}" if caption else f"step {t}",
                        step=int(t), ax=ax)
        fig.tight_layout()
        fig.canvas.draw()
        frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
        plt.close(fig)
    imageio.mimsave(path, frames, duration=1000 / fps, loop=0)
    return len(frames)


# --- a study folder --------------------------------------------------------------------------

def _who(trace: pd.Series) -> str:
    budget = (f"{int(trace['learning_steps']):,} env steps" if "learning_steps" in trace
              and str(trace["learning_steps"]) not in ("", "nan") else "")
    return (f"{label(trace['agent'], trace['representation'], trace.get('gamma', 'na'))}, run {int(trace['run_seed'])},"
            f" trained {budget}; {int(trace['rows'])}x{int(trace['cols'])} {trace['scenario']}")


def _gamma_text(gamma: object) -> str:
    """A gamma cell as one text whichever way its CSV column was read: ``"na"``, ``"0.99"``, ``"1"``."""
    return "na" if gamma in ("na", "", None) or pd.isna(gamma) else f"{float(gamma):g}"


def recorded_episodes(folder: Path, summary: pd.DataFrame, max_steps: int, best_only: bool = False,
                      latents: str = "episode") -> list[tuple[EpisodeTrace, str, int]]:
    """The learners' recorded test episodes, replayed, best learner first: (trace, caption, run seed)."""
    path = Path(folder) / "episode.csv"
    if not path.exists():
        return []
    traces = pd.read_csv(path, keep_default_na=False)
    # gamma is part of a setting: two gammas of one learner are two settings, each with its own score
    keys = [k for k in ("agent", "representation", "gamma", "rows", "cols", "scenario")
            if k in traces.columns and k in summary.columns]
    if "gamma" in keys:  # read as float in one frame and as text ("na" rows) in the other
        traces, summary = (f.assign(gamma=f["gamma"].map(_gamma_text)) for f in (traces, summary))
    score = summary.groupby(keys)["mean_return_mean"].max().rename("score").reset_index()
    traces = traces.merge(score, on=keys, how="inner").sort_values(["score", "run_seed"], ascending=[False, True],
                                                                   kind="stable")
    if best_only and len(traces):
        traces = traces[(traces[keys] == traces.iloc[0][keys]).all(axis=1)]
    out = []
    for _, row in traces.iterrows():
        kwargs = {"rows": int(row["rows"]), "cols": int(row["cols"]), "scenario": str(row["scenario"]),
                  "max_steps": max_steps, "latents": latents}
        trace = replay(kwargs, int(row["episode_seed"]), [int(a) for a in str(row["actions"]).split()])
        out.append((trace, episode_caption(trace, _who(row), int(row["episode_seed"])), int(row["run_seed"])))
    return out


def reference_episodes(summary: pd.DataFrame, max_steps: int, bank_start: int, count: int = 12,
                       latents: str = "episode") -> list[tuple[EpisodeTrace, str, int]]:
    """Seek-and-sense's first ``count`` test episodes of the summary's first setting (run seed = index in the bank)."""
    from baselines import make_policy
    from baselines.reference_stats import env_params
    from leak_env.evaluation import episode_trace

    rows, cols, scenario = int(summary["rows"].iloc[0]), int(summary["cols"].iloc[0]), str(summary["scenario"].iloc[0])
    kwargs = {"rows": rows, "cols": cols, "scenario": scenario, "representation": "belief_state",
              "max_steps": max_steps, "latents": latents}
    policy = make_policy("seek", rows, cols, env_params(kwargs))
    out = []
    for n in range(count):
        seed = bank_start + n
        actions = [int(a) for a in episode_trace(policy, kwargs, seed)["actions"].split()]
        trace = replay(kwargs, seed, actions)
        who = f"seek-and-sense (reference policy); {rows}x{cols} {scenario}"
        out.append((trace, episode_caption(trace, who, seed), n))
    return out


def gallery_choice(episodes: Sequence[tuple[EpisodeTrace, str, int]]) -> list[tuple[EpisodeTrace, str]]:
    """The first correct, the first wrong and the longest of ``episodes`` (each once, those that exist)."""
    chosen: list[int] = []
    for outcome in ("correct", "wrong"):
        found = [i for i, (t, _, _) in enumerate(episodes) if t.outcome == outcome]
        if found:
            chosen.append(found[0])
    longest = max(range(len(episodes)), key=lambda i: len(episodes[i][0].actions))
    if longest not in chosen:
        chosen.append(longest)
    return [episodes[i][:2] for i in chosen]


def _study_numbers(folder: Path) -> tuple[dict, pd.DataFrame]:
    config = json.loads((folder / "config.json").read_text())
    return config, pd.read_csv(folder / "summary.csv")


LATE_FIGURES = ("curves_steps", "curves_expected")
"""The curve figures of an env-step budget drawn again over the second half of learning (``<name>_late.png``)."""
LATE_ZOOM = 2.0
"""How many times a panel's full y range must exceed its second half's for ``<name>_late.png`` to be drawn."""


def draw_study(folder: Path) -> list[Path]:
    """Draw every figure of a finished study into ``folder/figures`` (its old PNGs removed); return the paths."""
    from studies.summary import block_rows, per_run_of_folder

    folder = Path(folder)
    out_dir = folder / "figures"
    out_dir.mkdir(exist_ok=True)
    for old in out_dir.glob("*.png"):
        old.unlink()
    config, summary = _study_numbers(folder)
    curves = block_rows(pd.read_csv(folder / "curves.csv"))
    runs = per_run_of_folder(folder)
    latents = config.get("latents", "episode")
    levels = reference_levels(summary, int(config["max_steps"]), latents)
    paths = []
    learners = curves[curves["gamma"].astype(str) != "na"]
    if not learners.empty:
        normalised = with_normalised_score(learners, latents)
        by_episodes = config.get("budget", "episodes") == "episodes"
        for name, x, y, frame in (("curves_steps", "learning_steps", "mean_return", learners),
                                  ("curves_expected", "learning_steps", "mean_expected_return", learners),
                                  ("curves_normalised", "learning_steps", "normalised_score", normalised),
                                  ("curves_episodes", "learning_episodes", "mean_return", learners)):
            if (name == "curves_episodes" and not by_episodes) or y not in frame:
                continue
            axes = curve_grid(frame, levels, x, y)
            title = {"mean_return": "test return", "mean_expected_return": "expected test return given the readings",
                     "normalised_score": "normalised test score"}[y]
            axes[0, 0].figure.suptitle(f"{folder.name}: {title} over learning", x=0.02, ha="left")
            spans = [np.ptp(ax.get_ylim()) for ax in axes.ravel() if ax.axison]
            paths.append(_save(axes[0, 0].figure, out_dir / f"{name}.png"))
            if name in LATE_FIGURES and config.get("budget", "episodes") == "steps":
                # Where early test blocks stretch a panel's axis (greedy PPO's first blocks under
                # reading B lie 700 points below its plateau), the second half of learning is
                # drawn again on its own axis, so the plateau and the references can be told apart.
                # Only under an env-step budget, where every learner of a panel is tested up to the
                # same env step; under an episode budget a learner that reports early would end
                # before half of one that aborts, and drop out. A panel left with no spread (a
                # learner at the abort level alone) zooms nothing.
                late = curve_grid(frame, levels, x, y, late=True)
                if any(full > LATE_ZOOM * np.ptp(ax.get_ylim()) and np.ptp(ax.get_ylim()) > 1e-6
                       for full, ax in zip(spans, [ax for ax in late.ravel() if ax.axison], strict=True)):
                    late[0, 0].figure.suptitle(f"{folder.name}: {title}, second half of learning", x=0.02, ha="left")
                    paths.append(_save(late[0, 0].figure, out_dir / f"{name}_late.png"))
                else:
                    plt.close(late[0, 0].figure)
    paths += _draw_aggregates(out_dir, pd.read_csv(folder / "aggregate.csv", keep_default_na=False,
                                                   na_values=[""]), runs, folder.name)
    max_steps, bank = int(config["max_steps"]), int(config.get("test_bank_start", 1_000_000))
    learned = recorded_episodes(folder, summary, max_steps, latents=latents)
    references = reference_episodes(summary, max_steps, bank, latents=latents)
    fig, ax = plt.subplots(figsize=(5.2, 5.4))
    episode_picture(*(learned or references)[0][:2], ax=ax)
    paths.append(_save(fig, out_dir / "episode.png"))
    # The learners' episodes first; seek-and-sense's show a correct or wrong report none made.
    choice = gallery_choice(learned) if learned else []
    outcomes = {trace.outcome for trace, _ in choice}
    for outcome in ("correct", "wrong"):
        found = [r[:2] for r in references if r[0].outcome == outcome]
        if outcome not in outcomes and found:
            choice.append(found[0])
    axes = episode_gallery(choice)
    paths.append(_save(axes[0].figure, out_dir / "gallery.png"))
    return paths


def with_normalised_score(curves: pd.DataFrame, latents: str = "episode") -> pd.DataFrame:
    """``curves`` with each test block's ``normalised_score`` (of its mean return)."""
    from studies.summary import ceiling_return, report_at_once_return

    score = [float(stats.normalised_score(r.mean_return, report_at_once_return(r.rows, r.cols),
                                          ceiling_return(r.rows, r.cols, latents))) for r in curves.itertuples()]
    return curves.assign(normalised_score=score)


AGGREGATE_WORDS = {"normalised_score": ("normalised scores", ""),
                   "normalised_expected_score": ("normalised expected scores", "_expected")}
"""Per score `studies.summary.AGGREGATE_PREFIX` aggregates: its words in titles, its files' suffix."""


TOP_SPAN = 0.1
"""`top_agents`: how far below the best IQM (in normalised score) an agent may lie and be drawn among the leaders."""
TOP_ZOOM = 5.0
"""`top_agents`: how many times the leaders' span the whole figure's must exceed for them to be drawn again."""


def top_agents(aggregate: pd.DataFrame, prefix: str = "") -> list[str]:
    """The agents whose IQM lies within `TOP_SPAN` of the best, where they are worth a figure of their own.

    That is where at least two agents lie there, at least one lies below, and the IQM estimates
    of all span more than `TOP_ZOOM` times the leaders' (their intervals included); else none.
    """
    iqm = aggregate[(aggregate["metric"] == prefix + "iqm") & (aggregate["other"].fillna("") == "")]
    leaders = iqm[iqm["estimate"] >= iqm["estimate"].max() - TOP_SPAN]
    if len(leaders) < 2 or len(leaders) == len(iqm):
        return []
    values = leaders[["estimate", "ci_low", "ci_high"]].to_numpy(dtype=float)
    span = np.nanmax(values) - np.nanmin(values)
    whole = iqm["estimate"].max() - iqm["estimate"].min()
    return leaders["agent"].tolist() if whole > TOP_ZOOM * max(span, 1e-9) else []


def _aggregate_title(fig: plt.Figure, text: str) -> None:
    """An interval-estimate figure's title, above its panels' titles however few agents make it short.

    The panels' tops lie at 0.88 of the figure's height; their titles and the title itself take about
    0.45 inch above them.
    """
    fig.suptitle(text, x=0.02, ha="left", y=max(0.98, 0.88 + 0.45 / fig.get_figheight()))


def _draw_aggregates(out_dir: Path, aggregate: pd.DataFrame, runs: pd.DataFrame, name: str) -> list[Path]:
    """aggregate, profiles and improvement PNGs of each normalised score ``aggregate`` holds.

    With ``aggregate<suffix>_top.png`` where the leaders are squeezed (`top_agents`).
    """
    from studies.summary import AGGREGATE_PREFIX

    aggregate = aggregate.assign(other=aggregate["other"].fillna(""))
    tasks = int(aggregate["tasks"].iloc[0]) if len(aggregate) else 0
    paths = []
    for score, prefix in AGGREGATE_PREFIX.items():
        words, suffix = AGGREGATE_WORDS[score]
        if not (aggregate["metric"] == prefix + "iqm").any() or score not in runs:
            continue
        axes = interval_estimates(aggregate, prefix=prefix)
        _aggregate_title(axes[0].figure, f"{name}: {words} over {tasks} setting(s), 95% stratified-bootstrap intervals")
        paths.append(_save(axes[0].figure, out_dir / f"aggregate{suffix}.png"))
        top = top_agents(aggregate, prefix)
        if top:
            # The leaders share the top of an axis that also spans reporting at once: drawn
            # again on their own axis, so their intervals can be told apart.
            axes = interval_estimates(aggregate[aggregate["agent"].isin(top)], prefix=prefix)
            _aggregate_title(axes[0].figure, f"{name}: {words} of the agents within {TOP_SPAN} of the best IQM "
                                             f"over {tasks} setting(s)")
            paths.append(_save(axes[0].figure, out_dir / f"aggregate{suffix}_top.png"))
        fig, ax = plt.subplots(figsize=(9, 4.5))
        performance_profiles(runs, ax, score=score)
        ax.set_title(f"{name}: performance profiles of {words} over {tasks} setting(s)", fontsize="medium")
        paths.append(_save(fig, out_dir / f"profiles{suffix}.png"))
        pairs = aggregate[aggregate["metric"] == prefix + "p_improvement"]
        if len(pairs):
            n = pairs["agent"].nunique()
            fig, ax = plt.subplots(figsize=(6.5, 0.35 * n + 1.6))
            improvement_probabilities(aggregate, ax, prefix=prefix)
            ax.set_title(f"{name}: probability of improvement ({words}), 95% intervals", fontsize="medium")
            paths.append(_save(fig, out_dir / f"improvement{suffix}.png"))
    return paths


def draw_combined(folder: Path) -> list[Path]:
    """The aggregate figures of a `studies.summary.combine` folder (every setting of every part)."""
    from studies.summary import COMBINED_RUNS

    folder = Path(folder)
    out_dir = folder / "figures"
    out_dir.mkdir(exist_ok=True)
    for old in out_dir.glob("*.png"):
        old.unlink()
    aggregate = pd.read_csv(folder / "aggregate.csv", keep_default_na=False, na_values=[""])
    return _draw_aggregates(out_dir, aggregate, pd.read_csv(folder / COMBINED_RUNS), folder.name)


def animate_study(folder: Path, seed: int, out: Path | None = None, fps: int = 4) -> tuple[Path, int]:
    """The GIF of run ``seed``'s recorded episode of the study's best learner; (path, frames)."""
    folder = Path(folder)
    config, summary = _study_numbers(folder)
    max_steps, latents = int(config["max_steps"]), config.get("latents", "episode")
    episodes = (recorded_episodes(folder, summary, max_steps, best_only=True, latents=latents)
                or reference_episodes(summary, max_steps, int(config.get("test_bank_start", 1_000_000)),
                                      latents=latents))
    found = [e for e in episodes if e[2] == seed]
    if not found:
        raise ValueError(f"{folder} has no recorded episode of run seed {seed}; choose one of "
                         f"{', '.join(str(e[2]) for e in episodes)}")
    trace, caption, _ = found[0]
    path = Path(out) if out else folder / "figures" / f"episode_seed{seed}.gif"
    path.parent.mkdir(parents=True, exist_ok=True)
    return path, animate_episode(trace, path, caption, fps)


def _save(fig: plt.Figure, path: Path) -> Path:
    """Save ``fig`` as the PNG ``path`` through a temporary file and a rename: a stop leaves no half file.

    The write is `leak_env.files.writing`'s, as every other file's.
    """
    path = Path(path)
    try:
        with writing(path) as tmp:
            fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    finally:
        plt.close(fig)
    return path
