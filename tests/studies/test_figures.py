"""studies.figures: every figure function drawn headless from small synthetic frames."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import pytest  # noqa: E402

from studies import figures  # noqa: E402


def _curves(runs: int = 5, agents=("linear_q", "dqn")) -> pd.DataFrame:
    """Runs tested at different env steps (as SB3 runs are), on one setting."""
    rng = np.random.default_rng(0)
    out = []
    for agent in agents:
        for seed in range(runs):
            steps = np.sort(rng.choice(np.arange(1_000, 9_000, 500), 3, replace=False)).tolist() + [10_000]
            for block, x in enumerate([0, *steps]):
                out.append(dict(agent=agent, representation="ego_0", gamma=1.0, rows=3, cols=3, scenario="corr_corr",
                                run_seed=seed, block=block, learning_steps=x, learning_episodes=x // 20,
                                mean_return=-900 + 0.03 * x + rng.normal(0, 20)))
    return pd.DataFrame(out)


LEVELS = pd.DataFrame([
    dict(rows=3, cols=3, scenario="corr_corr", label="seek", kind="reference", mean_return=-620.0),
    dict(rows=3, cols=3, scenario="corr_corr", label="report at once", kind="report_at_once", mean_return=-889.0),
    dict(rows=3, cols=3, scenario="corr_corr", label="ceiling", kind="ceiling", mean_return=-571.0),
    dict(rows=3, cols=3, scenario="corr_corr", label="abort", kind="abort", mean_return=-3000.0),
])


def test_curves_have_aligned_x_and_a_band_at_every_x():
    curves = _curves()
    aligned = figures.aligned_curves(curves)
    for _, curve in aligned.groupby("agent"):
        # Every x is one where all five runs are defined (the union of their test points).
        assert curve["learning_steps"].is_monotonic_increasing and curve["learning_steps"].iloc[-1] == 10_000
        assert len(curve) > 4 and curve[["ci_low", "ci_high"]].notna().all().all()
        assert (curve["ci_low"] <= curve["mean"]).all() and (curve["mean"] <= curve["ci_high"]).all()
    # At x = 0 and 10,000 every run was tested: the mean is the plain mean of the runs there.
    at_end = curves[(curves.agent == "dqn") & (curves.learning_steps == 10_000)]["mean_return"].mean()
    assert aligned[(aligned.agent == "dqn")]["mean"].iloc[-1] == pytest.approx(at_end)
    fig, ax = plt.subplots()
    assert figures.learning_curves(curves, LEVELS, ax=ax) is ax
    assert ax.get_xlabel() == "learning env steps"
    assert len(ax.collections) == 2  # one band per agent
    labels = ax.get_legend_handles_labels()[1]
    assert "seek (reference)" in labels and any(t.get_text().startswith("abort") for t in ax.texts)
    plt.close(fig)


def test_the_y_axis_spans_the_curves_and_references_and_marks_a_far_abort_at_its_edge():
    curves = _curves()  # -900 to -600
    fig, ax = plt.subplots()
    figures.learning_curves(curves, LEVELS, ax=ax)
    low, high = ax.get_ylim()
    assert -1200 < low < -850 and -620 < high < -450  # the curves, seek, the ceiling and report at once; not -3000
    edge = [t.get_text() for t in ax.texts if t.get_text().startswith("abort")]
    assert edge == ["abort (never reports) -3,000 ↓ (below)"]
    assert figures._steps_text(2_500_000) == "2.5M" and figures._steps_text(25_600) == "25.6k"
    plt.close(fig)
    aborting = curves.assign(mean_return=curves["mean_return"] - 2000)  # a learner near the abort level
    fig, ax = plt.subplots()
    figures.learning_curves(aborting, LEVELS, ax=ax)
    assert ax.get_ylim()[0] < -3000  # the abort line is drawn now: the curves reach it
    plt.close(fig)


def test_a_learner_that_aborts_every_test_is_written_at_the_edge_not_drawn_down_to_the_abort():
    """compare's linear Q aborts every test episode: its curve at -3,000 stretched every panel to
    -3,000, so the other learners and the references shared its top tenth."""
    curves = _curves(agents=("dqn", "linear_q"))
    curves.loc[curves["agent"] == "linear_q", "mean_return"] = -3000.0
    fig, ax = plt.subplots()
    figures.learning_curves(curves, LEVELS, ax=ax)
    low, high = ax.get_ylim()
    assert -1200 < low < -850 and -620 < high < -450  # as without linear Q
    texts = [t.get_text() for t in ax.texts]
    assert "linear_q ego_0, γ=1: -3,000 at every test (aborts) ↓" in texts
    assert "abort (never reports) -3,000 ↓ (below)" in texts
    assert any(name.startswith("linear_q") for name in ax.get_legend_handles_labels()[1])  # still in the legend
    plt.close(fig)
    curves.loc[(curves["agent"] == "linear_q") & (curves["block"] == 2), "mean_return"] = -2500.0  # it reported once
    fig, ax = plt.subplots()
    figures.learning_curves(curves, LEVELS, ax=ax)
    assert ax.get_ylim()[0] < -3000 and not any("at every test" in t.get_text() for t in ax.texts)
    plt.close(fig)


def test_every_reference_policy_has_its_own_colour_and_dash():
    levels = pd.concat([LEVELS, pd.DataFrame([
        dict(rows=3, cols=3, scenario="corr_corr", label=name, kind="reference", mean_return=value)
        for name, value in (("seek_tuned", -560.0), ("infotaxis", -625.0), ("wait_tuned", -580.0))])])
    fig, ax = plt.subplots()
    figures.learning_curves(_curves(), levels, ax=ax)
    lines = {line.get_label(): line for line in ax.get_lines() if line.get_label().endswith("(reference)")}
    assert len(lines) == 4
    from matplotlib.colors import to_hex

    assert len({to_hex(line.get_color()) for line in lines.values()}) == 4
    assert len({line._unscaled_dash_pattern for line in lines.values()}) == 4  # four dash patterns
    plt.close(fig)


def test_report_at_once_is_drawn_at_its_measured_mean_where_the_study_ran_it():
    row = dict(agent="report_at_once", representation="belief_state", gamma="na", rows=3, cols=3, scenario="corr_corr",
               mean_return_mean=-899.0, mean_expected_return_mean=-8000 / 9)
    levels = figures.reference_levels(pd.DataFrame([row]), max_steps=1000)
    at_once = levels[levels["kind"] == "report_at_once"].iloc[0]
    assert at_once["mean_return"] == -899.0 and at_once["mean_expected_return"] == pytest.approx(-888.89, abs=0.01)
    assert figures.reference_levels(pd.DataFrame([{**row, "agent": "seek"}]), 1000).query(
        "kind == 'report_at_once'")["mean_return"].iloc[0] == pytest.approx(-8000 / 9)  # not run: its expectation


def test_the_ceiling_is_drawn_where_the_tables_print_it():
    """The drawn ceiling was a 20,000-world estimate (3x3 under reading B: -204.2) while the tables
    print the exact sum (-206.7); on 3x3 it is the exact ceiling of both readings."""
    from baselines.ceiling import exact_information_ceiling

    row = dict(agent="seek", representation="belief_state", gamma="na", rows=3, cols=3, scenario="corr_corr",
               mean_return_mean=-599.0)
    for latents in ("episode", "step"):
        levels = figures.reference_levels(pd.DataFrame([row]), 1000, latents)
        drawn = levels.query("kind == 'ceiling'")["mean_return"].iloc[0]
        assert drawn == pytest.approx(-1000 * (1 - exact_information_ceiling(3, 3, latents=latents)), abs=1e-9)
    assert drawn == pytest.approx(-206.7, abs=0.05)


def test_fewer_than_five_runs_draw_runs_not_a_band():
    curves = _curves(runs=2, agents=("ppo",))
    assert figures.aligned_curves(curves)["ci_low"].isna().all()
    fig, ax = plt.subplots()
    figures.learning_curves(curves, ax=ax)
    assert len(ax.collections) == 0 and len(ax.lines) == 1 + 2  # the mean and each run
    assert "2 runs" in ax.get_legend_handles_labels()[1][0]
    plt.close(fig)


def test_curve_grid_has_a_facet_per_grid_and_scenario():
    curves = pd.concat([_curves(), _curves().assign(scenario="wrong_corr"), _curves().assign(rows=5, cols=5)])
    axes = figures.curve_grid(curves, LEVELS)
    assert axes.shape == (2, 2)
    assert [a.get_title() for a in axes[0]] == ["3x3, corr_corr", "3x3, wrong_corr"]
    assert not axes[1, 1].axison  # no 5x5 wrong_corr rows
    plt.close(axes[0, 0].figure)


def test_one_colour_per_agent_in_every_figure():
    curves = _curves()
    fig, ax = plt.subplots()
    figures.learning_curves(curves, ax=ax)
    by_label = {line.get_label(): line.get_color() for line in ax.lines}
    assert by_label["dqn ego_0, γ=1"] == figures.style("dqn", "ego_0", 1.0)["color"]
    runs = curves[curves.block == 4].assign(normalised_score=lambda f: (f.mean_return + 889) / 318)
    fig2, ax2 = plt.subplots()
    figures.performance_profiles(runs, ax2)
    assert {line.get_label(): line.get_color() for line in ax2.lines if not line.get_label().startswith("_")} \
        == by_label
    # The base hue is the agent's, whatever figure; representations shade it, gamma < 1 dashes.
    assert figures.style("infotaxis")["color"] == figures.agent_colour("infotaxis")
    assert figures.style("linear_q", "ego_1")["color"] != figures.style("linear_q", "ego_2")["color"]
    assert figures.style("linear_q", "ego_1", 0.99)["linestyle"] == "--"
    # A sampled policy's line differs from its greedy policy's even where the shade darkens both.
    assert figures.style("ppo_bc", "ego_5", 1.0)["linestyle"] == "-"
    assert figures.style("ppo_bc_sampled", "ego_5", 1.0)["linestyle"] == ":"
    assert figures.style("ppo_sampled", "ego_2", 0.99)["linestyle"] == "-."
    assert len(set(figures.AGENT_COLOURS.values())) == len(figures.AGENT_COLOURS)
    plt.close(fig)
    plt.close(fig2)


def _aggregate(runs_a: int = 6, runs_b: int = 2) -> pd.DataFrame:
    rows = []
    for agent, runs, shift in (("linear_q/ego_0/1", runs_a, 0.5), ("seek/belief_state/na", 6, 0.7),
                               ("dqn/ego_0/1", runs_b, 0.2)):
        over = "runs" if runs >= 5 else "runs < 5"
        for metric in ("median", "iqm", "mean", "optimality_gap"):
            est = shift if metric != "optimality_gap" else 1 - shift
            low, high = (est - 0.1, est + 0.1) if runs >= 5 else (np.nan, np.nan)
            rows.append(dict(agent=agent, metric=metric, other="", tasks=3, runs=runs, ci_over=over, estimate=est,
                             ci_low=low, ci_high=high))
    for a, b, p in (("linear_q/ego_0/1", "seek/belief_state/na", 0.3), ("linear_q/ego_0/1", "dqn/ego_0/1", 0.8)):
        rows.append(dict(agent=a, metric="p_improvement", other=b, tasks=3, runs=2, ci_over="runs < 5", estimate=p,
                         ci_low=np.nan, ci_high=np.nan))
    return pd.DataFrame(rows)


def test_interval_estimates_and_probability_of_improvement():
    axes = figures.interval_estimates(_aggregate())
    assert [a.get_title() for a in axes] == ["Median", "IQM", "Mean", "Optimality gap"]
    ticks = [t.get_text() for t in axes[0].get_yticklabels()]
    assert ticks == ["dqn ego_0, γ=1 (runs < 5)", "linear_q ego_0, γ=1", "seek"]  # by IQM, best on top
    assert len(axes[1].patches) == 2  # interval bars for the agents with >= 5 runs only
    plt.close(axes[0].figure)
    fig, ax = plt.subplots()
    figures.improvement_probabilities(_aggregate(), ax)
    assert ax.get_xlabel() == "P(linear_q ego_0, γ=1 > Y)"
    assert [t.get_text() for t in ax.get_yticklabels()] == ["dqn ego_0, γ=1", "seek"]
    plt.close(fig)



def test_one_setting_draws_one_panel_and_the_expected_metrics_their_own():
    one = _aggregate().assign(tasks=1)
    axes = figures.interval_estimates(one)
    assert [a.get_title() for a in axes] == ["Mean over runs (one setting)"]
    plt.close(axes[0].figure)
    # The expected-return metrics are drawn from their own rows, not the realised ones.
    both = pd.concat([_aggregate(), _aggregate().assign(metric=lambda f: "expected_" + f["metric"],
                                                        estimate=lambda f: f["estimate"] - 0.4,
                                                        ci_low=lambda f: f["ci_low"] - 0.4,
                                                        ci_high=lambda f: f["ci_high"] - 0.4)])
    axes = figures.interval_estimates(both, prefix="expected_")
    # Estimates 0.2, 0.5, 0.7 less 0.4, and the reference line at 0.
    assert sorted(round(float(line.get_xdata()[0]), 6) for line in axes[2].lines) == [-0.2, 0.0, 0.1, 0.3]
    # The axis spans what is drawn, not a fixed -1 to 1.
    low, high = axes[2].get_xlim()
    assert -0.3 < low < -0.2 and 0.4 < high < 0.5  # -0.2 to 0.4 drawn
    plt.close(axes[0].figure)
    axes = figures.interval_estimates(both)  # the realised return's, without the expected rows
    assert sorted(round(float(line.get_xdata()[0]), 6) for line in axes[2].lines) == [0.0, 0.2, 0.5, 0.7]
    plt.close(axes[0].figure)
    with pytest.raises(ValueError, match="no metric named expected_median"):
        figures.interval_estimates(_aggregate(), prefix="expected_")
    fig, ax = plt.subplots()
    figures.improvement_probabilities(both.assign(estimate=lambda f: f["estimate"].where(
        f["metric"] != "expected_p_improvement", 0.9)), ax, prefix="expected_")
    assert sorted(round(line.get_xdata()[0], 6) for line in ax.lines) == [0.5, 0.9, 0.9]  # and the line at 0.5
    plt.close(fig)

def _trace():
    # A 3x3 corr_corr episode: east, sense twice, report the cell it is in.
    return figures.replay({"rows": 3, "cols": 3, "scenario": "corr_corr"}, 1_000_000, [2, 4, 4, 5])


@pytest.mark.parametrize("kwargs, actions, outcomes", [
    ({"rows": 3, "cols": 3, "scenario": "corr_corr"}, [2, 4, 4, 1, 4, 5], {"correct", "wrong"}),
    # reading B; the report at the seventh action ends it, the eighth is never taken
    ({"rows": 2, "cols": 3, "scenario": "wrong_corr", "latents": "step"}, [4, 2, 4, 4, 3, 4, 5, 0],
     {"correct", "wrong"}),
    ({"rows": 2, "cols": 2, "scenario": "corr_soft", "max_steps": 4}, [4, 4, 2, 4, 4, 4], {"abort"}),
    ({"rows": 3, "cols": 3, "scenario": "corr_corr"}, [4, 2], {"running"}),
])
def test_replay_is_the_envs_episode(kwargs, actions, outcomes):
    # The replay steps `leak_env.core` directly; the single env, stepped by hand, is the reference.
    from leak_env import LeakDetectionEnv

    for seed in (1_000_000, 7):
        trace = figures.replay(kwargs, seed, actions)
        env = LeakDetectionEnv(**kwargs)
        _, info = env.reset(seed=seed)
        beliefs, positions, total, n = [info["leak_belief"]], [info["position"]], 0.0, 0
        for action in actions:
            _, reward, terminated, _, info = env.step(action)
            beliefs.append(info["leak_belief"])
            positions.append(info["position"])
            total, n = total + reward, n + 1
            if terminated:
                break
        assert trace.actions.tolist() == actions[:n]
        np.testing.assert_array_equal(trace.beliefs, np.array(beliefs))
        np.testing.assert_array_equal(trace.positions, np.array(positions))
        assert trace.total == total
        assert (trace.outcome, trace.declared, trace.leak) == (
            info.get("outcome", "running"), info.get("declared"), tuple(info.get("leak", (-1, -1))))
        assert trace.outcome in outcomes


def test_episode_picture_shows_absolute_belief_path_senses_leak_and_declared():
    trace = _trace()
    assert len(trace.actions) == 4 and trace.beliefs.shape == (5, 3, 3) and trace.outcome in ("correct", "wrong")
    fig, ax = plt.subplots()
    figures.episode_picture(trace, "caption", ax=ax)
    image = ax.images[0]
    assert image.get_clim() == (0.0, 1.0)  # absolute scale, not the belief's own maximum
    assert len(fig.axes) == 2 and fig.axes[1].get_ylabel() == "leak belief"  # the colorbar
    labels = ax.get_legend_handles_labels()[1]
    assert {"start", "helicopter", "sensed", "leak", "declared"} <= set(labels)
    assert "2" in [t.get_text() for t in ax.texts]  # two senses in one cell
    # The declared frame sits inside the leak's: both show when the report is correct.
    leak, declared = (p for p in ax.patches if p.get_label() in ("leak", "declared"))
    assert declared.get_width() < leak.get_width()
    plt.close(fig)
    axes = figures.episode_gallery([(trace, "a"), (trace, "b")])
    assert len(axes) == 2 and [a.get_title() for a in axes] == ["a", "b"]
    plt.close(axes[0].figure)


def test_animation_has_a_frame_per_step(tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    trace = _trace()
    path = tmp_path / "episode.gif"
    assert figures.animate_episode(trace, path, "caption") == len(trace.actions) + 1
    assert len(imageio.mimread(path)) == len(trace.actions) + 1
    assert figures.animate_episode(trace, tmp_path / "short.gif", max_frames=3) == 3


def test_gallery_choice_takes_correct_wrong_and_longest():
    trace = _trace()
    wrong = trace._replace(outcome="wrong")
    longest = trace._replace(outcome="abort", actions=np.zeros(9, int))
    chosen = figures.gallery_choice([(trace._replace(outcome="correct"), "c", 0), (wrong, "w", 1),
                                     (longest, "l", 2)])
    assert [c for _, c in chosen] == ["c", "w", "l"]


def test_recorded_episodes_rank_each_gamma_as_its_own_setting():
    """thesis_step_a2_2x2 records linear_q at gamma 0.99 and 1: the best setting is one gamma only."""
    import json
    from pathlib import Path

    folder = Path(__file__).resolve().parents[2] / "results" / "thesis_step_a2_2x2"
    summary = pd.read_csv(folder / "summary.csv")
    episodes = pd.read_csv(folder / "episode.csv", keep_default_na=False)
    assert episodes["gamma"].nunique() == 2
    learners = summary[summary["agent"] == "linear_q"]
    best = learners.loc[learners["mean_return_mean"].idxmax()]
    expected = episodes[(episodes["representation"] == best["representation"])
                        & (episodes["gamma"] == best["gamma"])]
    max_steps = json.loads((folder / "config.json").read_text())["max_steps"]
    found = figures.recorded_episodes(folder, summary, max_steps, best_only=True, latents="step")
    assert len(found) == len(expected) > 0
    assert {caption.split(",")[1].strip() for _, caption, _ in found} == {f"γ={float(best['gamma']):g}"}
    assert sorted(seed for _, _, seed in found) == sorted(expected["run_seed"].tolist())


@pytest.mark.parametrize(("report", "ceiling"), [(-889.0, -571.0), (-990.0, -863.0)])
def test_level_labels_sit_beside_their_lines_and_apart(report, ceiling):
    """Agents that abort lie on the abort line: its label must not sit on their curves; the
    ceiling's label sits above its line, report at once's below its own, so on 10x10 (where the
    two levels are -990 and -863 on a y axis down to -3,000) the two labels do not overlap."""
    levels = LEVELS.assign(mean_return=LEVELS["kind"].map(
        {"reference": -620.0 if ceiling > -620 else -930.0, "report_at_once": report, "ceiling": ceiling,
         "abort": -3000.0}))
    fig, ax = plt.subplots()
    ax.plot([0, 10_000], [-3000, -700])
    figures._draw_levels(levels, "mean_return", ax)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    labels = {t.get_text().split(" ")[0]: t for t in ax.texts}
    assert set(labels) == {"abort", "report", "information"}
    boxes = {word: text.get_window_extent(renderer) for word, text in labels.items()}
    for word, value in (("abort", -3000.0), ("report", report), ("information", ceiling)):
        line_y = ax.transData.transform((0, value))[1]
        if word == "information":
            assert boxes[word].y0 >= line_y, (word, boxes[word], line_y)
        else:
            assert boxes[word].y1 <= line_y, (word, boxes[word], line_y)
    assert ax.get_ylim()[0] < -3000
    assert not boxes["report"].overlaps(boxes["information"]), (boxes["report"], boxes["information"])
    plt.close(fig)


def test_an_interrupted_figure_write_leaves_no_partial_png(tmp_path, monkeypatch):
    """A figure was saved in place: a stop mid-write left half a PNG under its final name."""
    import matplotlib.figure

    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    figures._save(fig, tmp_path / "curves.png")
    whole = (tmp_path / "curves.png").read_bytes()
    assert whole.startswith(b"\x89PNG")

    def half_then_stop(self, fname, *args, **kwargs):
        if hasattr(fname, "write"):
            fname.write(whole[:100])
        else:
            Path(fname).write_bytes(whole[:100])
        raise KeyboardInterrupt

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", half_then_stop)
    fig, ax = plt.subplots()
    with pytest.raises(KeyboardInterrupt):
        figures._save(fig, tmp_path / "curves.png")
    with pytest.raises(KeyboardInterrupt):
        figures._save(fig, tmp_path / "profiles.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curves.png"]  # the old, whole one
    assert (tmp_path / "curves.png").read_bytes() == whole


def test_the_second_half_of_learning_is_drawn_on_its_own_axis():
    """compare_step's greedy PPO starts 700 points below its plateau: the full axis squashed the
    plateau and the tuned references into a band a tenth of the panel high."""
    curves = _curves(agents=("ppo",))  # -900 + 0.03 x: -900 at 0, -600 at 10,000
    curves.loc[curves["block"] == 0, "mean_return"] = -1600.0  # the first test, at 0 steps
    start = curves.loc[curves["block"] == 1, "learning_steps"].max()  # every run tested again by then
    assert start < 9_000
    fig, ax = plt.subplots()
    figures.learning_curves(curves, LEVELS, ax=ax, start=start)
    low, high = ax.get_ylim()
    assert ax.get_xlim()[0] >= start - 1_000  # no test point before it is drawn
    assert -950 < low and high < -500  # the later points (above -900 - 60), seek -620 and the ceiling -571
    assert "report at once -889 ↓ (below)" in [t.get_text() for t in ax.texts]
    plt.close(fig)
    fig, ax = plt.subplots()
    figures.learning_curves(curves, LEVELS, ax=ax)
    assert ax.get_ylim()[0] < -1600  # the full axis reaches the first blocks
    plt.close(fig)
    axes = figures.curve_grid(curves, LEVELS, late=True)
    assert axes[0, 0].get_title() == "3x3, corr_corr, second half of learning"
    assert axes[0, 0].get_xlim()[0] >= 4_000  # half of the last test point, 10,000
    plt.close(axes[0, 0].figure)


def _iqms(values: dict[str, tuple[float, float, float]]) -> pd.DataFrame:
    return pd.DataFrame([dict(agent=a, metric="iqm", other="", tasks=6, runs=5, ci_over="runs", estimate=e,
                              ci_low=lo, ci_high=hi) for a, (e, lo, hi) in values.items()])


def test_the_leaders_get_an_axis_of_their_own_where_the_rest_squeezes_them():
    # compare_step's shape: four agents between 0.89 and 0.93, seek at 0.73, reporting at once at 0.
    leaders = {"seek_tuned": (0.927, 0.927, 0.927), "centre_tuned": (0.915, 0.915, 0.915),
               "ppo_sampled": (0.905, 0.903, 0.907), "ppo": (0.897, 0.889, 0.901)}
    aggregate = _iqms({**leaders, "seek": (0.728, 0.728, 0.728), "report_at_once": (0.0, 0.0, 0.0)})
    assert figures.top_agents(aggregate) == list(leaders)  # within 0.1 of 0.927; spans 0.038 of 0.927
    assert figures.top_agents(aggregate, "expected_") == []  # no such metric
    # Leaders that span more than a fifth of the whole need no zoom; one leader alone neither.
    wide = _iqms({"a": (0.9, 0.80, 0.99), "b": (0.85, 0.7, 0.95), "c": (0.5, 0.4, 0.6)})
    assert figures.top_agents(wide) == []
    assert figures.top_agents(_iqms({"a": (0.9, 0.9, 0.9), "b": (0.1, 0.1, 0.1)})) == []
    assert figures.top_agents(_iqms(leaders)) == []  # nobody below the leaders: the figure is already theirs


def test_an_aggregate_figure_s_title_clears_its_panels_titles_however_few_agents():
    # Three agents make a short figure, where the title at matplotlib's default height overlapped.
    axes = figures.interval_estimates(_aggregate())
    fig = axes[0].figure
    figures._aggregate_title(fig, "a study: normalised scores over 3 setting(s), 95% stratified-bootstrap intervals")
    renderer = fig.canvas.get_renderer()
    title = fig._suptitle.get_window_extent(renderer)
    assert all(title.y0 >= ax.title.get_window_extent(renderer).y1 for ax in axes)
    plt.close(fig)
