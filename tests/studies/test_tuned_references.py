"""Reference policies tuned per grid, scenario and reading (``seek_tuned`` ..., `baselines/configs/references/`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import baselines.reference_eval as reference_eval
import baselines.reference_stats as reference_stats
from baselines import make_policy
from baselines.reference_stats import env_params, tuned_reference_file
from leak_env.evaluation import TEST_BANK_START, evaluate
from studies.config import StudyConfig
from studies.harness import run_study
from studies.run_files import read_csv


def _write(folder, policy, config, rows=3, cols=3, scenario="corr_corr", latents="episode", **setting):
    record = {"policy": policy, "config": config,
              "setting": {"rows": rows, "cols": cols, "scenario": scenario, "latents": latents, **setting}}
    (folder / f"{policy}_{rows}x{cols}_{scenario}_{latents}.json").write_text(json.dumps(record))


@pytest.fixture
def tuned(tmp_path, monkeypatch):
    folder = tmp_path / "references"
    folder.mkdir()
    monkeypatch.setattr(reference_stats, "TUNED_REFERENCES", folder)
    _write(folder, "seek", {"threshold": 0.55, "patience": 3})
    _write(folder, "seek", {"threshold": 0.9, "patience": 17}, latents="step")
    return folder


BASE = dict(name="t", agents=("seek", "seek_tuned"), grids=((3, 3),), test_episodes=30)


def test_a_tuned_policy_plays_its_files_values_for_its_reading_and_the_untuned_one_its_defaults(tuned, tmp_path):
    settings = (("episode", {"threshold": 0.55, "patience": 3}), ("step", {"threshold": 0.9, "patience": 17}))
    for latents, values in settings:
        config = StudyConfig(**BASE, latents=latents)
        runs = {r.agent: r for r in config.runs()}
        assert dict(runs["seek_tuned"].options) == values
        assert runs["seek"].options == ()
        folder = run_study(config, tmp_path / latents, backend="serial", quiet=True)
        rows = read_csv(folder / "tests.csv")
        env_kwargs = {**runs["seek"].env_kwargs, "representation": "belief_state"}
        for agent, options in (("seek_tuned", values), ("seek", {})):
            ours = [float(r["return"]) for r in rows if r["agent"] == agent]
            policy = make_policy("seek", 3, 3, env_params(env_kwargs), **options)
            assert ours == [r["return"] for r in evaluate(policy, env_kwargs, runs["seek"].test_seeds)]
        assert [r["return"] for r in rows if r["agent"] == "seek_tuned"] != [r["return"] for r in rows
                                                                            if r["agent"] == "seek"]


def test_agent_options_override_the_tuned_file(tuned):
    runs = StudyConfig(**BASE, agent_options={"seek_tuned": {"patience": 5}}).runs()
    assert dict(next(r for r in runs if r.agent == "seek_tuned").options) == {"threshold": 0.55, "patience": 5}


def test_a_missing_tuned_file_names_it_and_the_command_that_writes_it(tuned):
    with pytest.raises(ValueError, match=r"seek_5x5_corr_corr_step\.json does not exist; write it with "
                                         r"python -m baselines\.reference_eval tune-files --policies seek "
                                         r"--shapes 5x5 --scenarios corr_corr --latents step"):
        StudyConfig(**{**BASE, "grids": ((3, 3), (5, 5))}, latents="step")


def test_a_file_of_another_setting_or_with_a_bad_value_is_refused(tuned):
    (tuned / "seek_3x3_corr_corr_episode.json").write_text(json.dumps(
        {"policy": "seek", "config": {"threshold": 0.5, "patience": 2},
         "setting": {"rows": 5, "cols": 5, "scenario": "corr_corr", "latents": "episode"}}))
    with pytest.raises(ValueError, match=r"was tuned on \{'rows': 5, 'cols': 5\}, not \{'rows': 3, 'cols': 3\}"):
        StudyConfig(**BASE)
    _write(tuned, "seek", {"threshold": 1.5, "patience": 2})
    with pytest.raises(ValueError, match=r"threshold must be a number in \[0, 1\]; got 1.5"):
        StudyConfig(**BASE)


def test_tune_file_writes_the_best_grid_point_by_the_expected_return(tmp_path, monkeypatch):
    grid = {"threshold": (0.6, 0.97), "patience": (2, 24)}
    monkeypatch.setitem(reference_eval.SETTING_GRIDS, "seek", grid)
    path = reference_eval.tune_file("seek", 2, 2, "corr_corr", "step", 60, command="a test", out=tmp_path)
    assert path == tmp_path / tuned_reference_file("seek", 2, 2, "corr_corr", "step").name
    record = json.loads(path.read_text())
    kwargs = reference_eval.env_kwargs_of(2, 2, "corr_corr", 1000, "step")
    seeds = range(reference_eval.TUNING_BANK_START, reference_eval.TUNING_BANK_START + 60)
    scores = {}
    for threshold in grid["threshold"]:
        for patience in grid["patience"]:
            policy = make_policy("seek", 2, 2, env_params(kwargs), threshold=threshold, patience=patience)
            scores[threshold, patience] = np.mean([r["expected_return"] for r in evaluate(policy, kwargs, seeds)])
    best = max(scores, key=scores.get)
    assert (record["config"]["threshold"], record["config"]["patience"]) == best
    assert record["top"][0]["mean_expected_return"] == pytest.approx(scores[best])
    assert record["setting"] == {"rows": 2, "cols": 2, "scenario": "corr_corr", "latents": "step", "max_steps": 1000}
    assert record["command"] == "a test" and record["bank"] == {"start": 2_000_000, "episodes": 60}
    monkeypatch.setattr(reference_stats, "TUNED_REFERENCES", tmp_path)
    assert reference_stats.tuned_reference_options("seek", 2, 2, "corr_corr", "step") == record["config"]


def test_the_committed_tuned_seek_beats_the_untuned_one_under_reading_b_as_measured_independently():
    # An independent implementation (SPEC.md section 7) measured +124.8 [+94.0, +155.9] for the
    # threshold 0.97 / 24 senses rule over seek on these 1,000 episodes of 3x3 corr_corr under B.
    options = reference_stats.tuned_reference_options("seek", 3, 3, "corr_corr", "step")
    kwargs = reference_eval.env_kwargs_of(3, 3, "corr_corr", 1000, "step")
    seeds = range(TEST_BANK_START, TEST_BANK_START + 1000)
    tuned = evaluate(make_policy("seek", 3, 3, env_params(kwargs), **options), kwargs, seeds)
    untuned = evaluate(make_policy("seek", 3, 3, env_params(kwargs)), kwargs, seeds)
    lead = np.mean([a["expected_return"] - b["expected_return"] for a, b in zip(tuned, untuned, strict=True)])
    assert lead > 90.0
    assert np.mean([r["return"] for r in untuned]) == pytest.approx(-354.0, abs=0.05)  # seek's committed figure


def test_the_committed_table_row_is_what_tuned_table_writes(tmp_path):
    import shutil

    name = "seek_3x3_corr_corr_step.json"
    shutil.copy(reference_stats.TUNED_REFERENCES / name, tmp_path / name)
    (row,) = [line for line in reference_eval.tuned_table(tmp_path).splitlines() if line.startswith("| seek |")]
    readme = (reference_stats.TUNED_REFERENCES / "README.md").read_text()
    assert row in readme.splitlines()
    assert row.startswith("| seek | 3x3 | corr_corr | B | patience=24 threshold=0.97 |")  # SPEC.md section 7's rule


def test_tuned_table_writes_between_the_configs_readmes_markers_and_leaves_the_prose(tmp_path):
    import shutil

    name = "seek_3x3_corr_corr_step.json"
    shutil.copy(reference_stats.TUNED_REFERENCES / name, tmp_path / name)
    readme = tmp_path / "README.md"
    readme.write_text("prose before\n<!-- report:tuned_references -->\nan old table\n"
                      "<!-- /report:tuned_references -->\nprose after\n")
    reference_eval.main(["tuned-table", "--folder", str(tmp_path), "--bank", "20"])
    lines = readme.read_text().splitlines()
    assert lines[:2] == ["prose before", "<!-- report:tuned_references -->"]
    assert lines[-2:] == ["<!-- /report:tuned_references -->", "prose after"]
    assert "an old table" not in lines and any(line.startswith("| seek | 3x3 | corr_corr | B |") for line in lines)
    # The committed README carries the same pair of markers, so the command can rewrite it.
    committed = (reference_stats.TUNED_REFERENCES / "README.md").read_text()
    start, end = "<!-- report:tuned_references -->", "<!-- /report:tuned_references -->"
    assert committed.count(start) == committed.count(end) == 1
