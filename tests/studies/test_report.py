"""``python -m studies report``: results/README.md's generated tables, and the statistics they use."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from studies import report, stats
from studies.summary import ceiling_return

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


def test_the_tables_come_from_the_csvs_between_their_markers(results):
    readme = results / "README.md"
    assert report.report(readme, check=True) == ["references_tuned", "compare_step", "headroom"]
    assert "old" in readme.read_text()  # --check writes nothing
    assert report.report(readme) == ["references_tuned", "compare_step", "headroom"]
    text = readme.read_text()
    assert text.startswith("# Results\n\nprose\n<!-- report:references_tuned -->\n|") and text.endswith("end\n")
    assert "old" not in text and "more prose" in text
    ceiling_b = ceiling_return(3, 3, "step")
    assert (f"| B | 3x3 | corr_corr | seek_tuned | -243.7 [-255.0, -232.0] | -256.4 [-282.0, -230.0] | 80.0% | "
            f"31.0 | {ceiling_b:.1f} |") in text
    rows = [line for line in text.splitlines() if line.startswith("| 3x3 | corr_corr |")]
    assert [line.split(" | ")[2] for line in rows[:3]] == ["seek_tuned", "ppo_scale", "seek"]  # by expected return
    # The learner 10 points below the best tuned reference, significantly; each run gains 5 per block.
    assert ("| 3x3 | corr_corr | ppo_scale | seek_tuned | -10.0 [-14.0, -6.0] | 0.003 | below (significant) | "
            "still improving: +25.0 [+25.0, +25.0] (block 10 - 5) |") in text
    # Headroom: the ceiling less the best tuned reference (-243.7) and the best learner (-250.0).
    assert (f"| 3x3 | corr_corr | {ceiling_b:.1f} | seek_tuned -243.7 | ppo_scale -250.0 | {ceiling_b + 243.7:.1f} | "
            f"{ceiling_b + 250.0:.1f} |") in text
    assert report.report(readme, check=True) == []  # written once, it is what the code gives


def test_a_marker_without_a_table_or_a_table_without_markers_is_an_error(results):
    readme = results / "README.md"
    readme.write_text(readme.read_text() + "<!-- report:nothing -->\n<!-- /report:nothing -->\n")
    with pytest.raises(ValueError, match="README.md: the file marks a table 'nothing' that no code writes"):
        report.report(readme)
    readme.write_text("<!-- report:compare_step -->\n<!-- /report:compare_step -->\n")
    with pytest.raises(ValueError, match="lacks the markers of headroom, references_tuned"):
        report.report(readme)


def test_the_committed_readmes_are_what_the_code_writes():
    assert report.report_all(check=True) == {path: [] for path in report.DOCUMENTS}
