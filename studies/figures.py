"""Every figure of a study, drawn from its CSVs with seaborn.

The plot functions are pure: they take a DataFrame (and an optional ``ax``), draw, and return
the axes; only `draw_study` writes PNG files, under ``<study>/figures/``.
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # figures are files; no display is needed or assumed

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402

LABEL = ["agent", "representation", "gamma"]


def _label(frame: pd.DataFrame) -> pd.Series:
    gamma = frame["gamma"].map(lambda g: "" if pd.isna(g) or g == "na" else f", γ={float(g):g}")
    rep = frame["representation"].where(frame["representation"] != "belief_state", "")
    return frame["agent"] + rep.map(lambda r: f" {r}" if r else "") + gamma


def learning_curves(curves: pd.DataFrame, ax: plt.Axes | None = None) -> plt.Axes:
    """Test return vs learning episodes (thesis Figs. 21-30): mean over runs, 95% band.

    ``curves`` holds one setting's rows of ``curves.csv``: one test-block mean per run.
    """
    ax = ax or plt.gca()
    learners = curves[curves["learning_episodes"].fillna(0) > 0]
    sns.lineplot(data=learners.assign(curve=_label(learners)), x="learning_episodes", y="mean_return",
                 hue="curve", errorbar=("ci", 95), n_boot=1000, seed=0, marker="o", ax=ax)
    ax.set_xlabel("learning episodes")
    ax.set_ylabel("mean test return")
    _legend_outside(ax)
    return ax


def _legend_outside(ax: plt.Axes) -> None:
    """The legend right of the axes, where it hides no data."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def normalised_scores(
    summary: pd.DataFrame, by: str = "rows", ax: plt.Axes | None = None, floor: float = -2.0,
) -> plt.Axes:
    """Normalised score (0 = report at once, 1 = information ceiling) per agent, by ``by``.

    Grids are ordered by size. Scores reach -15 (a learner that aborts every test episode), which
    would flatten every other bar, so the axis stops at ``floor``: a bar below it is cut there and
    its mean is printed at its foot (the numbers are in ``summary.csv``).
    """
    ax = ax or plt.gca()
    frame = summary.assign(curve=_label(summary))
    frame = frame.assign(grid=frame["rows"].astype(str) + "x" + frame["cols"].astype(str))
    x = "grid" if by == "rows" else by
    if x == "grid":
        order = list(frame.sort_values(["rows", "cols"])["grid"].drop_duplicates())
    else:
        order = sorted(frame[x].unique(), key=str)
    hues = sorted(frame["curve"].unique())
    colours = sns.color_palette("tab20" if len(hues) > 10 else "tab10", len(hues))
    width = 0.8 / max(1, len(hues))
    low, high = 0.0, 1.0  # the axis spans at least report-at-once to the ceiling
    for i, hue in enumerate(hues):
        part = frame[frame["curve"] == hue].groupby(x)[
            ["normalised_score_mean", "normalised_score_ci_low", "normalised_score_ci_high"]].mean()
        part = part.reindex(order)
        pos = np.arange(len(order)) + (i - (len(hues) - 1) / 2) * width
        mean = part["normalised_score_mean"].to_numpy()
        err = np.vstack([mean - part["normalised_score_ci_low"].to_numpy(),
                         part["normalised_score_ci_high"].to_numpy() - mean])
        ax.bar(pos, mean, width, yerr=err, label=hue, capsize=2, color=colours[i])
        if np.isfinite(mean).any():
            low, high = min(low, np.nanmin(mean - err[0])), max(high, np.nanmax(mean + err[1]))
        for p, m in zip(pos, mean, strict=True):
            if m < floor:
                ax.text(p, floor, f"{m:.1f}", rotation=90, ha="center", va="bottom", fontsize="x-small")
    ax.set_xticks(np.arange(len(order)), order)
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    ax.set_ylim(bottom=max(low, floor) - 0.05, top=high + 0.1)
    ax.set_ylabel("normalised score")
    ax.set_xlabel(x)
    _legend_outside(ax)
    return ax


def episode_picture(image: np.ndarray, title: str, ax: plt.Axes | None = None) -> plt.Axes:
    """An env's ``rgb_array`` frame: belief heatmap with the helicopter's path."""
    ax = ax or plt.gca()
    ax.imshow(image)
    ax.set_title(title, fontsize="small")
    ax.set_axis_off()
    return ax


def _replay(env_kwargs: dict, seed: int, actions: str) -> tuple[np.ndarray, str | None]:
    """The last frame and the outcome of the episode of ``seed`` played by ``actions``.

    The seed and the actions are the whole episode (`leak_env.evaluation.episode_trace`).
    """
    from leak_env import LeakDetectionEnv

    env = LeakDetectionEnv(**env_kwargs, render_mode="rgb_array")
    env.reset(seed=seed)
    info: dict = {}
    for action in actions.split():
        _, _, terminated, _, info = env.step(int(action))
        if terminated:
            break
    return env.render(), info.get("outcome")


def _replayed_frame(trace: pd.Series, max_steps: int) -> tuple[np.ndarray, str]:
    """The last frame of a trained agent's episode, replayed from an ``episode.csv`` row."""
    seed = int(trace["episode_seed"])
    env_kwargs = {"rows": int(trace["rows"]), "cols": int(trace["cols"]), "scenario": str(trace["scenario"]),
                  "max_steps": max_steps}
    image, outcome = _replay(env_kwargs, seed, str(trace["actions"]))
    label = trace["agent"] + (f" {trace['representation']}" if trace["representation"] != "belief_state" else "")
    return image, (f"{label}, trained {int(trace['learning_steps']):,} env steps\n"
                   f"{trace['rows']}x{trace['cols']} {trace['scenario']}, test seed {seed}: {outcome}")


def _best_trace(folder: Path, summary: pd.DataFrame) -> pd.Series | None:
    """The ``episode.csv`` row of the learner with the best mean test return, if any."""
    path = folder / "episode.csv"
    if not path.exists():
        return None
    traces = pd.read_csv(path, keep_default_na=False)
    best = None
    for _, trace in traces.iterrows():
        match = summary[(summary["agent"] == trace["agent"]) & (summary["representation"] == trace["representation"])
                        & (summary["rows"] == trace["rows"]) & (summary["scenario"] == trace["scenario"])]
        if match.empty:
            continue
        score = float(match["mean_return_mean"].max())
        if best is None or score > best[0]:
            best = (score, trace)
    return None if best is None else best[1]


def _episode_frame(rows: int, cols: int, scenario: str, seed: int = 0) -> tuple[np.ndarray, str]:
    from baselines import make_policy  # a reference policy, where a study has no trained agent's episode
    from baselines.reference_stats import env_params
    from leak_env.evaluation import episode_trace

    env_kwargs = {"rows": rows, "cols": cols, "scenario": scenario, "representation": "belief_state"}
    policy = make_policy("seek", rows, cols, env_params(env_kwargs))
    image, outcome = _replay(env_kwargs, seed, episode_trace(policy, env_kwargs, seed)["actions"])
    return image, f"seek-and-sense, {rows}x{cols} {scenario}, seed {seed}: {outcome}"


def draw_study(folder: Path) -> list[Path]:
    """Draw every figure of a finished study into ``folder/figures``; return the paths."""
    folder = Path(folder)
    out_dir = folder / "figures"
    out_dir.mkdir(exist_ok=True)
    curves = pd.read_csv(folder / "curves.csv")
    summary = pd.read_csv(folder / "summary.csv")
    paths = []
    sns.set_theme(style="whitegrid")
    for (rows, cols, scenario), group in curves.groupby(["rows", "cols", "scenario"]):
        if group["learning_episodes"].fillna(0).max() <= 0:
            continue
        fig, ax = plt.subplots(figsize=(9, 4.5))
        learning_curves(group, ax)
        ax.set_title(f"{rows}x{cols}, {scenario}")
        paths.append(_save(fig, out_dir / f"curves_{rows}x{cols}_{scenario}.png"))
    for by in ("rows", "scenario"):
        fig, ax = plt.subplots(figsize=(9, 4.5))
        normalised_scores(summary, by, ax)
        paths.append(_save(fig, out_dir / f"normalised_by_{'grid' if by == 'rows' else by}.png"))
    trace = _best_trace(folder, summary)
    if trace is not None:
        max_steps = int(json.loads((folder / "config.json").read_text())["max_steps"])
        image, title = _replayed_frame(trace, max_steps)
    else:
        rows, cols = int(summary["rows"].iloc[0]), int(summary["cols"].iloc[0])
        image, title = _episode_frame(rows, cols, str(summary["scenario"].iloc[0]))
    fig, ax = plt.subplots(figsize=(4, 4))
    episode_picture(image, title, ax)
    paths.append(_save(fig, out_dir / "episode.png"))
    return paths


def draw_combined(folder: Path) -> list[Path]:
    """The normalised-score figures of a `studies.summary.combine` folder, by grid and by scenario."""
    folder = Path(folder)
    out_dir = folder / "figures"
    out_dir.mkdir(exist_ok=True)
    summary = pd.read_csv(folder / "summary.csv").assign(representation="")  # one per part
    sns.set_theme(style="whitegrid")
    paths = []
    for by in ("rows", "scenario"):
        fig, ax = plt.subplots(figsize=(10, 5))
        normalised_scores(summary, by, ax)
        paths.append(_save(fig, out_dir / f"normalised_by_{'grid' if by == 'rows' else by}.png"))
    return paths


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
