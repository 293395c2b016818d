"""``python -m studies report``: results/README.md's generated tables, and the statistics they use."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from baselines.ceiling import exact_information_ceiling
from studies import report, stats
from studies import report_compare as compare
from studies import report_format as format_
from studies import report_thesis as thesis

# --- the plateau statistics -------------------------------------------------------------------


def test_block_difference_is_paired_over_runs():
    earlier = np.array([-300.0, -250.0, -400.0, -350.0, -280.0])
    later = earlier + np.array([10.0, 12.0, 8.0, 11.0, 9.0])  # every run gains 8 to 12 points
    difference = stats.block_difference(later, earlier)
    assert difference.mean == pytest.approx(10.0)
    assert 8.0 <= difference.ci_low < 10.0 < difference.ci_high <= 12.0  # the runs' spread of -400..-250 is paired out
    assert stats.plateau_verdict(difference) == stats.IMPROVING


def test_plateau_verdicts():
    assert stats.plateau_verdict(stats.Interval(-5.0, -9.0, -1.0)) == stats.DECLINING
    assert stats.plateau_verdict(stats.Interval(1.0, -3.0, 5.0)) == stats.PLATEAU
    few = stats.block_difference(np.array([1.0, 2.0]), np.array([0.0, 0.0]))
    assert few.mean == 1.5 and stats.plateau_verdict(few) == stats.TOO_FEW_RUNS
    with pytest.raises(ValueError, match="one value per run"):
        stats.block_difference(np.ones(5), np.ones(4))


# --- the tables ------------------------------------------------------------------------------


def _summary_row(agent: str, expected: tuple, ret: tuple, **kw) -> dict:
    row = {"agent": agent, "representation": kw.pop("representation", "belief_state"), "gamma": kw.pop("gamma", "na"),
           "rows": 3, "cols": 3, "scenario": "corr_corr", "runs": 5, "ci_over": "runs",
           "correct_rate_mean": kw.pop("correct", 0.8), "abort_rate_mean": 0.0, "mean_length_mean": 31.0}
    for metric, (mean, low, high) in (("mean_expected_return", expected), ("mean_return", ret)):
        row.update({f"{metric}_mean": mean, f"{metric}_ci_low": low, f"{metric}_ci_high": high})
    return row


@pytest.fixture
def results(tmp_path):
    for latents in ("episode", "step"):
        folder = tmp_path / f"references_tuned_{latents}"
        folder.mkdir()
        pd.DataFrame([_summary_row("seek", (-375.3, -380.7, -370.1), (-364.2, -394.5, -334.8)),
                      _summary_row("seek_tuned", (-243.7, -255.0, -232.0), (-256.4, -282.0, -230.0))]
                     ).to_csv(folder / "summary.csv", index=False)
    step = tmp_path / "compare_step_3x3"
    step.mkdir()
    pd.DataFrame([
        _summary_row("ppo_scale", (-250.0, -260.0, -240.0), (-255.0, -280.0, -230.0), representation="ego_0",
                     gamma=1.0),
        _summary_row("seek_tuned", (-240.0, -245.0, -235.0), (-250.0, -270.0, -230.0)),
        _summary_row("seek", (-375.0, -380.0, -370.0), (-354.0, -380.0, -330.0)),
    ]).to_csv(step / "summary.csv", index=False)
    # paired.csv holds each pair once, its agents in label order: seek_tuned - ppo_scale is +10.
    pd.DataFrame([{"rows": 3, "cols": 3, "scenario": "corr_corr", "agent_a": "ppo_scale/ego_0/1",
                   "agent_b": "seek_tuned/belief_state/na", "expected_diff_mean": -10.0, "expected_diff_ci_low": -14.0,
                   "expected_diff_ci_high": -6.0, "expected_p_holm": 0.003}]).to_csv(step / "paired.csv", index=False)
    blocks = [{"agent": "ppo_scale", "representation": "ego_0", "gamma": 1.0, "rows": 3, "cols": 3,
               "scenario": "corr_corr", "run_seed": seed, "block": block, "bank": "block",
               "mean_expected_return": -300.0 + 5 * block + seed} for seed in range(5) for block in range(11)]
    pd.DataFrame(blocks).to_csv(step / "curves.csv", index=False)
    (tmp_path / "README.md").write_text("# Results\n\nprose\n<!-- report:references_tuned -->\nold\n"
                                        "<!-- /report:references_tuned -->\nmore prose\n<!-- report:compare_step -->\n"
                                        "<!-- /report:compare_step -->\n<!-- report:headroom -->\n"
                                        "<!-- /report:headroom -->\nend\n")
    return tmp_path


B_TABLES = {name: report.TABLES[name] for name in ("references_tuned", "compare_step", "headroom")}


def test_the_tables_come_from_the_csvs_between_their_markers(results):
    readme = results / "README.md"
    assert report.report(readme, check=True, tables=B_TABLES) == ["references_tuned", "compare_step", "headroom"]
    assert "old" in readme.read_text()  # --check writes nothing
    assert report.report(readme, tables=B_TABLES) == ["references_tuned", "compare_step", "headroom"]
    text = readme.read_text()
    assert text.startswith("# Results\n\nprose\n<!-- report:references_tuned -->\n|") and text.endswith("end\n")
    assert "old" not in text and "more prose" in text
    # The ceiling on 3x3 is the exact sum over Gas patterns: 79.3% correct under reading B, -206.7.
    ceiling_b = -1000 * (1 - exact_information_ceiling(3, 3, latents="step"))
    assert ("| B | 3x3 | corr_corr | seek_tuned | -243.7 [-255.0, -232.0] | -256.4 [-282.0, -230.0] | 80.0% | "
            "31.0 | -206.7 (exact) |") in text
    rows = [line for line in text.splitlines() if line.startswith("| 3x3 | corr_corr |")]
    assert [line.split(" | ")[2] for line in rows[:3]] == ["seek_tuned", "ppo_scale", "seek"]  # by expected return
    # The learner 10 points below the best tuned reference, significantly; each run gains 5 per block.
    assert ("| 3x3 | corr_corr | ppo_scale | seek_tuned | -10.0 [-14.0, -6.0] | 0.003 | below (significant) | "
            "still improving: +25.0 [+25.0, +25.0] (block 10 - 5) |") in text
    # Headroom: the ceiling less the best tuned reference (-243.7) and the best learner (-250.0).
    assert (f"| 3x3 | corr_corr | -206.7 (exact) | seek_tuned -243.7 | ppo_scale (`compare_step`) -250.0 | "
            f"{ceiling_b + 243.7:.1f} | {ceiling_b + 250.0:.1f} |") in text
    assert report.report(readme, check=True, tables=B_TABLES) == []  # written once, it is what the code gives


def test_a_marker_without_a_table_or_a_table_without_markers_is_an_error(results):
    readme = results / "README.md"
    readme.write_text(readme.read_text() + "<!-- report:nothing -->\n<!-- /report:nothing -->\n")
    with pytest.raises(ValueError, match="README.md: the file marks a table 'nothing' that no code writes"):
        report.report(readme, tables=B_TABLES)
    readme.write_text("<!-- report:compare_step -->\n<!-- /report:compare_step -->\n")
    with pytest.raises(ValueError, match="lacks the markers of headroom, references_tuned"):
        report.report(readme, tables=B_TABLES)


def test_the_committed_readmes_are_what_the_code_writes():
    assert report.report_all(check=True) == {path: [] for path in report.DOCUMENTS}


# --- reading A's comparison tables, on a hand-made study ``compare_x`` beside ``compare`` -----------


def _write(folder, name, rows):
    folder.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(folder / name, index=False)


@pytest.fixture
def study(tmp_path):
    part = tmp_path / "compare_x_3x3"
    _write(part, "summary.csv", [
        _summary_row("seek", (-600.0, -630.0, -570.0), (-600.0, -630.0, -570.0), correct=0.41),
        _summary_row("centre", (-670.0, -700.0, -640.0), (-670.0, -700.0, -640.0), correct=0.34),
        _summary_row("dqn", (-650.0, -660.0, -640.0), (-650.0, -660.0, -640.0), correct=0.37, representation="ego_0",
                     gamma=1.0)])
    part_summary = pd.read_csv(part / "summary.csv")
    part_summary.loc[part_summary["agent"] == "dqn", ["abort_rate_mean", "mean_length_mean"]] = [0.004, 20.0]
    part_summary.to_csv(part / "summary.csv", index=False)
    # dqn - seek is -50 [-70, -30]; paired.csv names the pair in label order (dqn/... before seek/...).
    _write(part, "paired.csv", [{"rows": 3, "cols": 3, "scenario": "corr_corr", "agent_a": "dqn/ego_0/1",
                                 "agent_b": "seek/belief_state/na", "diff_mean": -50.0, "diff_ci_low": -70.0,
                                 "diff_ci_high": -30.0, "p_holm": 0.001}])
    learner = {"agent": "dqn", "representation": "ego_0", "gamma": 1.0, "rows": 3, "cols": 3, "scenario": "corr_corr"}
    seek = {**learner, "agent": "seek", "representation": "belief_state", "gamma": "na"}
    # Each run gains 5 points a block (15 from block 7 to 10); the clone-less seek scores -593 on every block.
    curves = [{**learner, "run_seed": s, "block": b, "bank": "block", "mean_return": -700.0 + 5 * b + s}
              for s in range(5) for b in range(11)]
    curves += [{**seek, "run_seed": s, "block": b, "bank": "block", "mean_return": -593.0}
               for s in range(5) for b in range(11)]
    curves += [{**learner, "run_seed": s, "block": 10, "bank": "final", "mean_return": -654.0 + 2 * s}
               for s in range(5)]
    _write(part, "curves.csv", curves)
    base = tmp_path / "compare_3x3"
    _write(base, "summary.csv", [_summary_row("dqn", (-684.0, -690.0, -678.0), (-684.0, -690.0, -678.0),
                                              correct=0.33, representation="ego_0", gamma=1.0)])
    _write(base, "curves.csv", [{**learner, "run_seed": s, "block": 10, "bank": "final",
                                 "mean_return": -690.0 + 3 * s} for s in range(5)])
    for name in ("compare_x_models_3x3", "compare_x_10x10"):  # another study's part, and a part of this one
        _write(tmp_path / name, "summary.csv", [_summary_row("seek", (-1.0, -1.0, -1.0), (-1.0, -1.0, -1.0))])
    _write(tmp_path / "compare_x", "aggregate.csv", [
        {"agent": "seek/belief_state/na", "metric": "iqm", "other": "", "estimate": 0.8, "ci_low": 0.8,
         "ci_high": 0.8},
        {"agent": "seek/belief_state/na", "metric": "mean", "other": "", "estimate": 0.81, "ci_low": 0.81,
         "ci_high": 0.81},
        {"agent": "dqn/ego_0/1", "metric": "iqm", "other": "", "estimate": 0.5, "ci_low": 0.4, "ci_high": 0.6},
        {"agent": "dqn/ego_0/1", "metric": "mean", "other": "", "estimate": 0.45, "ci_low": 0.3, "ci_high": 0.55},
        {"agent": "seek/belief_state/na", "metric": "p_improvement", "other": "dqn/ego_0/1", "estimate": 0.9,
         "ci_low": 0.8, "ci_high": 1.0}])
    return tmp_path


def test_a_study_s_parts_are_found_by_glob_smallest_grid_first(study):
    assert [f.name for f in format_.parts(study, "compare_x")] == ["compare_x_3x3", "compare_x_10x10"]


def test_the_final_bank_ranks_every_agent_with_other_studies_rows_beside(study):
    (study / "compare_x_10x10" / "summary.csv").unlink()
    text = compare.final_bank(study, "compare_x", others=(("compare", "dqn"),))
    assert text.splitlines() == [
        "| agent | 3x3 corr_corr |", "|---|---|",
        "| seek | -600 [-630, -570], 41%, 0%, 31.0 |",
        "| dqn | -650 [-660, -640], 37%, 0.4%, 20.0 |",
        "| centre | -670 [-700, -640], 34%, 0%, 31.0 |",
        "| dqn (`compare`) | -684 [-690, -678], 33%, 0%, 31.0 |"]


def test_the_best_learner_against_the_best_reference_with_its_plateau(study):
    (study / "compare_x_10x10" / "summary.csv").unlink()
    assert ("| 3x3 corr_corr | seek -600 | dqn -650 | -50.0 [-70.0, -30.0], Holm p 0.001 | "
            "+15.0 [+15.0, +15.0], still improving |") in compare.versus_best(study, "compare_x")
    assert ("| dqn | 3x3 corr_corr | -663 / -648 | +15.0 [+15.0, +15.0] | still improving |"
            in compare.plateaus(study, "compare_x"))
    assert ("| 3x3 corr_corr | seek -600 | -50.0 [-70.0, -30.0], Holm p 0.001 |"
            in compare.pairs(study, "compare_x", (("dqn", compare.BEST_REFERENCE),)))


def test_a_warm_started_learner_s_blocks_against_its_clone(study):
    (study / "compare_x_10x10" / "summary.csv").unlink()
    # Block 0 -698 (the mean of -700..-696), block 10 -648: +50 over the whole, +15 over the last three.
    assert ("| 3x3 corr_corr | dqn | -593 | -698 | -648 | +50.0 [+50.0, +50.0], still improving | "
            "+15.0 [+15.0, +15.0], still improving |") in compare.clone_blocks(study, "compare_x", ("dqn",))


def test_a_learner_against_the_same_learner_of_another_part(study):
    (study / "compare_x_10x10" / "summary.csv").unlink()
    row = [line for line in compare.versus_part(study, "compare_x").splitlines() if "| dqn |" in line][0]
    cells = row.strip("| ").split(" | ")
    assert cells[:4] == ["3x3 corr_corr", "dqn", "ego_0 -650", "ego_0 -684"]
    mean, low, high = (float(v) for v in cells[4].replace("[", "").replace("]", "").replace(",", "").split())
    # -650 - -684 = +34; run means resampled on their own stay within (-654..-646) - (-690..-678)
    assert mean == 34.0 and 24.0 <= low < 34.0 < high <= 44.0


def test_a_learner_against_the_same_learner_of_another_part_on_the_expected_return(study):
    """Under reading B (compare_step_tuned against compare_step) the parts compare the expected return."""
    (study / "compare_x_10x10" / "summary.csv").unlink()
    for folder, shift in (("compare_x_3x3", 100.0), ("compare_3x3", 0.0)):
        curves = pd.read_csv(study / folder / "curves.csv")
        curves.assign(mean_expected_return=curves["mean_return"] + shift).to_csv(study / folder / "curves.csv",
                                                                                index=False)
        summary = pd.read_csv(study / folder / "summary.csv")
        summary.assign(mean_expected_return_mean=summary["mean_return_mean"] + shift).to_csv(
            study / folder / "summary.csv", index=False)
    text = compare.versus_part(study, "compare_x", metric="mean_expected_return").splitlines()
    assert text[0].endswith("| expected return difference [95% CI over the runs of both] |")
    row = [line for line in text if "| dqn |" in line][0]
    cells = row.strip("| ").split(" | ")
    assert cells[:4] == ["3x3 corr_corr", "dqn", "ego_0 -550", "ego_0 -684"]  # -650 + 100 against -684 + 0
    assert cells[4].startswith("+134.0 [")


def test_a_learner_against_its_counterpart_of_another_name_in_another_part(study):
    """compare_scale's ppo_scale set beside compare's ppo: ``same`` names the counterpart."""
    (study / "compare_x_10x10" / "summary.csv").unlink()
    for name in ("summary.csv", "curves.csv"):  # compare's dqn, renamed: another part's name for it
        frame = pd.read_csv(study / "compare_3x3" / name)
        _write(study / "compare_y_3x3", name, frame.assign(agent="dqn_small").to_dict("records"))
    assert compare.versus_part(study, "compare_x", base="compare_y").splitlines()[2:] == []  # no same name
    (row,) = compare.versus_part(study, "compare_x", base="compare_y", same={"dqn": "dqn_small"}).splitlines()[2:]
    cells = row.strip("| ").split(" | ")
    assert cells[:4] == ["3x3 corr_corr", "dqn / dqn_small", "ego_0 -650", "ego_0 -684"]
    assert cells[4].startswith("+34.0 [")


def test_the_ranking_of_a_combined_folder(study):
    assert compare.ranking(study, "compare_x").splitlines()[2:] == [
        "| 1 | seek | 0.800 [0.800, 0.800] | 0.810 [0.810, 0.810] | 0.90 [0.80, 1.00] |",
        "| 2 | dqn (gamma 1) | 0.500 [0.400, 0.600] | 0.450 [0.300, 0.550] |  |"]


def test_the_ranking_on_the_expected_return_reads_its_own_metrics(study):
    """Under reading B the studies rank on the expected return: its metrics order the table, not the return's."""
    aggregate = pd.read_csv(study / "compare_x" / "aggregate.csv")
    expected = aggregate.assign(metric="expected_" + aggregate["metric"])
    expected.loc[expected["agent"] == "dqn/ego_0/1", ["estimate", "ci_low", "ci_high"]] = [0.95, 0.9, 0.99]
    expected.loc[expected["metric"] == "expected_p_improvement", ["agent", "other"]] = ["dqn/ego_0/1",
                                                                                        "seek/belief_state/na"]
    pd.concat([aggregate, expected]).to_csv(study / "compare_x" / "aggregate.csv", index=False)
    text = compare.ranking(study, "compare_x", expected=True).splitlines()
    assert "IQM normalised expected score [95% CI]" in text[0]
    assert text[2:] == ["| 1 | dqn (gamma 1) | 0.950 [0.900, 0.990] | 0.950 [0.900, 0.990] | 0.90 [0.80, 1.00] |",
                        "| 2 | seek | 0.800 [0.800, 0.800] | 0.810 [0.810, 0.810] |  |"]
    assert compare.ranking(study, "compare_x").splitlines()[2].startswith("| 1 | seek |")  # the return's as before


def test_the_ranking_names_the_representation_of_an_agent_ranked_on_several(study):
    """Linear Q on ``ego_0`` and ``ego_0+t`` at one discount are two rows: each names its view."""
    aggregate = pd.read_csv(study / "compare_x" / "aggregate.csv")
    other = aggregate[aggregate["agent"] == "dqn/ego_0/1"].assign(agent="dqn/ego_0+t/1")
    other[["estimate", "ci_low", "ci_high"]] -= 0.1
    improvement = pd.DataFrame([{"agent": "dqn/ego_0/1", "metric": "p_improvement", "other": "dqn/ego_0+t/1",
                                 "estimate": 0.7, "ci_low": 0.6, "ci_high": 0.8}])
    pd.concat([aggregate, other, improvement]).to_csv(study / "compare_x" / "aggregate.csv", index=False)
    assert [line.split(" | ")[1] for line in compare.ranking(study, "compare_x").splitlines()[2:]] == [
        "seek", "dqn `ego_0` (gamma 1)", "dqn `ego_0+t` (gamma 1)"]


def test_full_parts_gives_every_agent_s_mean_per_setting(tmp_path):
    _write(tmp_path / "compare_full_parts", "summary.csv", [
        _summary_row("seek", (-600.0, -630.0, -570.0), (-600.4, -630.0, -570.0)),
        _summary_row("dqn", (-650.0, -660.0, -640.0), (-649.6, -660.0, -640.0))])
    assert compare.full_parts(tmp_path).splitlines() == [
        "| setting | seek | dqn |", "|---|---|---|", "| 3x3 corr_corr | -600 | -650 |"]


# --- the thesis's sets, the reference policies, imitation and wall times ----------------------------


def _thesis_row(representation, gamma, ret, correct, abort):
    return {**_summary_row("linear_q", (ret, ret, ret), (ret, ret - 10, ret + 10), correct=correct, gamma=gamma,
                           representation=representation), "rows": 2, "cols": 2, "abort_rate_mean": abort}


def test_a_thesis_set_under_both_readings_takes_missing_b_rows_from_another_set(tmp_path):
    _write(tmp_path / "thesis_s_2x2", "summary.csv", [_thesis_row("ego_0", g, -3000.0, 0.0, 1.0) for g in (0.99, 1)]
           + [_thesis_row("bins_10", g, -2900.0, 0.01, 0.97) for g in (0.99, 1)])
    _write(tmp_path / "thesis_step_s_2x2", "summary.csv", [_thesis_row("ego_0", g, -1600.0 + 100 * g, 0.45, 0.5)
                                                           for g in (0.99, 1)])
    _write(tmp_path / "thesis_step_t_2x2", "summary.csv", [_thesis_row("bins_10", 1, -1585.0, 0.441, 0.509)])
    assert compare_rows(thesis.thesis_set(tmp_path, "s_2x2")) == [
        ["2x2", "ego_0", "-3000 [-3010, -2990], 0.0% correct, 100% abort",
         "-3000 [-3010, -2990], 0.0% correct, 100% abort", "-1501 [-1511, -1491], 45.0% correct, 50% abort",
         "-1500 [-1510, -1490], 45.0% correct, 50% abort"],
        ["2x2", "bins_10", "-2900 [-2910, -2890], 1.0% correct, 97% abort",
         "-2900 [-2910, -2890], 1.0% correct, 97% abort", "", "-1585 [-1595, -1575], 44.1% correct, 51% abort"]]


def compare_rows(text: str) -> list[list[str]]:
    return [line[2:-2].split(" | ") for line in text.splitlines()[2:]]


def test_the_reference_policies_under_both_readings(tmp_path):
    for latents, ret in (("episode", -599.0), ("step", -354.0)):
        _write(tmp_path / f"references_{latents}", "summary.csv",
               [_summary_row("seek", (ret, ret, ret), (ret, ret - 30, ret + 30), correct=0.41)])
    assert compare_rows(thesis.references_both(tmp_path)) == [
        ["seek", "-599 [-629, -569], 41%", "-354 [-384, -324], 41%"]]


def test_the_imitation_table_summarises_each_file_over_its_run_seeds(tmp_path):
    _write(tmp_path / "imitation", "seek_3x3_ego_0+t_rounds3.csv", [
        {"rows": 3, "cols": 3, "representation": "ego_0+t", "rounds": 3, "run_seed": s,
         "train_accuracy": 0.80 + s / 200, "clone_return": -660.0 + s, "clone_correct_rate": 0.39 + s / 200,
         "clone_abort_rate": 0.0, "teacher_return": -598.762, "diff_mean": -10.0} for s in range(5)])
    assert compare_rows(thesis.imitation(tmp_path)) == [
        ["3x3 `ego_0+t`", "seek + 3 DAgger rounds", "0.800-0.820", "-660, -659, -658, -657, -656", "39.0%-41.0%",
         "0.0%", "-599", "-10.0 [-10.0, -10.0]"]]


def test_wall_times_group_the_parts_of_one_invocation(tmp_path):
    for name, runs in (("p_3x3", {"a": 10.0, "b": 20.0}), ("p_5x5", {"c": 1234.4})):
        (tmp_path / name).mkdir()
        (tmp_path / name / "meta.json").write_text(json.dumps({
            "started": "2026-12-17T19:08:05+00:00", "wall_s_this_invocation": 5249.76, "git_commit": "019d00dd93",
            "wall_s_per_run": runs, "studies_run_together": ["p_3x3", "p_5x5"]}))
    assert compare_rows(thesis.wall_times(tmp_path)) == [
        ["2026-12-17 19:08", "019d00d", "5,250", "`p_3x3` 30, `p_5x5` 1,234", ""]]


def test_a_part_not_yet_run_is_estimated_from_the_committed_jobs_like_its_own(tmp_path):
    import shutil

    committed = tmp_path / "compare_3x3"
    committed.mkdir()
    for name in ("config.json", "meta.json"):
        shutil.copy(report.RESULTS / "compare_3x3" / name, committed / name)
    text = thesis.pending_parts(tmp_path, presets=("compare_step_learners",))
    rows = {line.split(" | ")[0].strip("| `"): line.split(" | ") for line in text.splitlines()[2:]}
    # compare_3x3's two linear Q jobs (five run seeds each, 256,000 env steps) took 24.6 and 46.7 s:
    # their median, 35.6 s, for each of compare_step_linear_3x3's 8 linear Q jobs and the deadline
    # part's 2; their tuned references have no counterpart there (a lower bound), seek and
    # report_at_once do (a few seconds).
    linear, deadline = rows["compare_step_linear_3x3"], rows["compare_step_deadline_3x3"]
    assert linear[1] == "18" and linear[2].startswith("at least 28") and linear[3] == "at least 0.0 h"
    assert 285 <= float(linear[2].removeprefix("at least ").replace(",", "")) < 300
    assert deadline[1] == "12" and 71 <= float(deadline[2].removeprefix("at least ").replace(",", "")) < 85
    assert linear[4] == deadline[4] == "centre_tuned x2, seek_tuned x2, wait_tuned x2"
    # DQN and PPO have counterparts there; QR-DQN, RecurrentPPO, ppo_bc and the tuned policies do not.
    sb3 = rows["compare_step_sb3_3x3"]
    assert sb3[2].startswith("at least ")
    assert sb3[4] == "centre_tuned x2, ppo_bc x10, qrdqn x10, recurrent_ppo x10, seek_tuned x2, wait_tuned x2"
    assert "compare_step_linear_5x5" in rows and "compare_step_sb3_10x10" in rows  # no 5x5 or 10x10 job committed
    (tmp_path / "compare_step_linear_3x3").mkdir()
    (tmp_path / "compare_step_linear_3x3" / "meta.json").write_text("{}")
    assert "compare_step_linear_3x3" not in thesis.pending_parts(tmp_path, presets=("compare_step_learners",))


def test_once_every_part_is_committed_no_part_is_pending(tmp_path):
    import shutil

    for part in ("compare_scale_3x3", "compare_scale_5x5", "compare_scale_10x10"):
        (tmp_path / part).mkdir()
        shutil.copy(report.RESULTS / part / "config.json", tmp_path / part / "config.json")
        (tmp_path / part / "meta.json").write_text(json.dumps({"wall_s_per_run": {"a": 3600.0, "b": 2000.0}}))
    assert compare_rows(thesis.pending_parts(tmp_path, presets=("compare_scale",))) == [
        ["none: every part is committed", "", "", "", "", ""],
        ["the parts committed (measured)", "", "16,800", "2.3 h", "", ""]]  # 3 x 5,600 s over 2 workers


def test_the_scale_tuning_table_reads_each_large_batch_ppo_study(tmp_path):
    record = {"env_kwargs": {"rows": 3, "cols": 3, "representation": "ego_0", "latents": "step"},
              "timesteps": 2_097_152, "score": "expected_return", "objective": "best",
              "all_trials": [
                  {"value": -256.8, "params": {"learning_rate": 3e-4, "net_arch": "64x64"}, "wall_s": 60.0},
                  {"value": -250.3, "params": {"learning_rate": 6.5e-4, "net_arch": "64x64"}, "wall_s": 90.0},
                  {"value": -274.0, "params": {"learning_rate": 9e-4, "net_arch": "64"}, "wall_s": 30.0}]}
    (tmp_path / "ppo_scale_3x3_ego_0.json").write_text(json.dumps(record))
    (tmp_path / "ppo_3x3_ego_0.json").write_text("{}")  # another learner's file: not in this table
    lines = report.scale_tuning(tmp_path, configs=tmp_path).splitlines()
    # Trial 1 is the best: 6.5 points above trial 0, having changed the learning rate only; 3 minutes in all.
    assert lines[2:] == ["| `ppo_scale_3x3_ego_0.json` | 3x3 `ego_0` B | 3 x 2,097,152 | expected_return, best | "
                         "-256.8 | -250.3 (trial 1) | +6.5 | learning_rate=0.00065 | 3 min |"]


def _final(row: dict, seeds: int, sense: float, move: float, expected: float) -> list[dict]:
    return [{**row, "run_seed": s, "block": 10, "bank": "final", "mean_sense": sense, "mean_move": move,
             "mean_expected_return": expected} for s in range(seeds)]


def test_the_step_learners_tables_split_each_gap_into_steps_and_reports(tmp_path):
    setting = {"rows": 3, "cols": 3, "scenario": "corr_corr"}
    seek = {**setting, "agent": "seek_tuned", "representation": "belief_state", "gamma": "na"}
    ppo = {**setting, "agent": "ppo_sampled", "representation": "ego_0", "gamma": 1.0}
    sb3 = tmp_path / "compare_step_sb3_3x3"
    _write(sb3, "summary.csv", [
        _summary_row("seek_tuned", (-250.0, -262.0, -238.0), (-240.0, -265.0, -215.0)),
        _summary_row("ppo_sampled", (-260.0, -262.0, -258.0), (-255.0, -258.0, -252.0), representation="ego_0",
                     gamma=1.0, correct=0.78)])
    _write(sb3, "paired.csv", [{**setting, "agent_a": "ppo_sampled/ego_0/1", "agent_b": "seek_tuned/belief_state/na",
                                "expected_diff_mean": -10.0, "expected_diff_ci_low": -13.0,
                                "expected_diff_ci_high": -7.0, "expected_p_holm": 0.0004}])
    # PPO senses 20 and moves 5 times an episode (costing 25), the tuned seek 24 and 6 (30): PPO
    # gains 5 on steps, so its -10 in expected return is -15 on the report's term.
    blocks = [{**ppo, "run_seed": s, "block": b, "bank": "block", "mean_expected_return": -300.0 + 4 * b}
              for s in range(5) for b in range(11)]
    _write(sb3, "curves.csv", blocks + _final(ppo, 5, 20.0, 5.0, -260.0) + _final(seek, 5, 24.0, 6.0, -250.0))
    # Linear Q at two discounts on one representation: two learners, told apart by gamma.
    linear = tmp_path / "compare_step_linear_3x3"
    lin = {**setting, "agent": "linear_q", "representation": "ego_0+t"}
    _write(linear, "summary.csv", [
        _summary_row("seek_tuned", (-250.0, -262.0, -238.0), (-240.0, -265.0, -215.0)),
        _summary_row("linear_q", (-700.0, -800.0, -600.0), (-700.0, -800.0, -600.0), representation="ego_0+t",
                     gamma=0.99, correct=0.5),
        _summary_row("linear_q", (-400.0, -420.0, -380.0), (-400.0, -420.0, -380.0), representation="ego_0+t",
                     gamma=1.0, correct=0.7)])
    _write(linear, "paired.csv", [
        {**setting, "agent_a": f"linear_q/ego_0+t/{g}", "agent_b": "seek_tuned/belief_state/na",
         "expected_diff_mean": d, "expected_diff_ci_low": d - 20, "expected_diff_ci_high": d + 20,
         "expected_p_holm": 1e-6} for g, d in (("0.99", -450.0), ("1", -150.0))])
    lin_blocks = [{**lin, "gamma": g, "run_seed": s, "block": b, "bank": "block",
                   "mean_expected_return": base + 0 * b} for g, base in ((0.99, -700.0), (1.0, -400.0))
                  for s in range(5) for b in range(11)]
    _write(linear, "curves.csv", lin_blocks + _final({**lin, "gamma": 0.99}, 5, 10.0, 30.0, -700.0)
           + _final({**lin, "gamma": 1.0}, 5, 40.0, 10.0, -400.0) + _final(seek, 5, 24.0, 6.0, -250.0))
    first, second = report.step_learners(tmp_path).split("\n\n")
    rows = compare_rows(first)
    assert [r[2] for r in rows] == ["seek_tuned", "ppo_sampled", "linear_q `ego_0+t` gamma 1",
                                    "linear_q `ego_0+t` gamma 0.99"]  # by expected return, the reference once
    assert rows[1][3:] == ["`compare_step_sb3_3x3`", "-260.0 [-262.0, -258.0]", "-255.0 [-258.0, -252.0]", "78.0%",
                           "0%", "20.0", "5.0"]
    assert rows[3][8:] == ["10.0", "30.0"]  # its own gamma's senses and moves, not the other's
    versus = {r[2]: r for r in compare_rows(second)}
    assert versus["ppo_sampled"][3:] == [
        "seek_tuned", "-10.0 [-13.0, -7.0]", "0.0004", "below (significant)",
        "still improving: +20.0 [+20.0, +20.0] (block 10 - 5)", "-4.0", "-1.0", "+5.0", "-15.0",
        "stops sooner and reports less surely"]
    # gamma 1: 50 steps (20 more than the seek) and -150 in all, so -130 on the report's term.
    assert versus["linear_q `ego_0+t` gamma 1"][6:] == [
        "below (significant)", "plateau: +0.0 [+0.0, +0.0] (block 10 - 5)", "+16.0", "+4.0", "-20.0", "-130.0",
        "takes more steps and reports less surely"]


def test_where_a_learner_loses_names_the_part_that_costs_it():
    assert report.loss_source(+5.0, -15.0, 0.0) == "stops sooner and reports less surely"
    assert report.loss_source(-5.0, -15.0, 0.0) == "takes more steps and reports less surely"
    assert report.loss_source(-8.0, +3.0, 0.0) == "reports more surely, but its extra steps cost more"
    assert report.loss_source(+1.0, +2.0, 0.0) == "ahead on both: fewer steps and surer reports"
    assert (report.loss_source(-8.0, -300.0, 0.113)
            == "aborts in 11% of episodes; takes more steps and reports less surely")
    assert report.loss_source(+1.0, -3.0, 0.004).startswith("stops sooner")  # below 0.5%: not named
    # Ahead overall, one part against it: not a loss.
    assert report.loss_source(-3.0, +8.0, 0.0) == "ahead: its surer reports outweigh its extra steps"
    assert report.loss_source(+8.0, -3.0, 0.0) == "ahead: its fewer steps outweigh its less sure reports"


def test_the_headroom_takes_the_best_learner_of_every_reading_b_study_of_the_grid(results):
    # A DQN of compare_step_sb3 above compare_step's PPO (-250.0); a reference policy there is no learner.
    _write(results / "compare_step_sb3_3x3", "summary.csv", [
        _summary_row("dqn", (-245.0, -250.0, -240.0), (-245.0, -250.0, -240.0), representation="ego_0", gamma=1.0),
        _summary_row("seek_tuned", (-200.0, -205.0, -195.0), (-200.0, -205.0, -195.0))])
    ceiling = -1000 * (1 - exact_information_ceiling(3, 3, latents="step"))
    assert compare_rows(report.headroom(results))[0][4:] == [
        "dqn (`compare_step_sb3`) -245.0", f"{ceiling + 243.7:.1f}", f"{ceiling + 245.0:.1f}"]
