"""The study harness: configs, resumability, determinism, backends, statistics, figures."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from studies.config import StudyConfig
from studies.harness import run_study
from studies.presets import PRESETS, preset
from studies.stops import StudyStopped
from studies.summary import summarise

TINY = dict(
    name="tiny", agents=("report_at_once", "seek"), grids=((2, 2),), seeds=(0, 1, 2),
    test_episodes=15, max_steps=60,
)


@pytest.fixture(autouse=True)
def one_code_version(monkeypatch):
    """The code's provenance, taken once per test: these tests resume what the same code wrote, and
    edits others save to a shared working tree meanwhile would make their resumes "mixed"
    (tests/studies/test_study_faults.py tests the refusal itself)."""
    from studies import provenance

    once = provenance.code_provenance()
    monkeypatch.setattr(provenance, "code_provenance", lambda: once)


def _study_cli(root, *extra):
    return [sys.executable, "-m", "studies", "run", "smoke", "--root", str(root), "--quiet", *extra]


def test_config_round_trip():
    config = PRESETS["thesis_b"][1]
    assert StudyConfig.from_json(config.to_json()) == config
    assert json.loads(config.to_json())["scenarios"][-1] == "wrong_hard"



def test_compare_steps_learners_share_its_banks_and_compare_scale_reads_as_compare():
    """The rows of compare_step's learner parts pair with compare_step's (the same test and final
    banks, reading B); ppo_bc learns from the seek tuned for each run's setting; compare_scale
    runs on compare's settings under reading A, with compare's learning deadline."""
    step = {c.grids[0]: c for c in PRESETS["compare_step"]}
    for part in PRESETS["compare_step_learners"]:
        runs, other = part.runs(), step[part.grids[0]]
        assert part.latents == other.latents == "step" and part.scenarios == other.scenarios
        assert {tuple(r.test_seeds) for r in runs} <= {tuple(r.test_seeds) for r in other.runs()}
        assert {tuple(r.final_seeds) for r in runs} <= {tuple(r.final_seeds) for r in other.runs()}
        for run in runs:
            if run.agent == "ppo_bc":
                assert dict(run.options)["warm_start_teacher"] == "seek_tuned"
    compare = {c.grids[0]: c for c in PRESETS["compare"]}
    for part in PRESETS["compare_scale"]:
        learner = next(r for r in part.runs() if r.agent == "ppo_scale")
        ppo = next(r for r in compare[part.grids[0]].runs() if r.agent == "ppo")
        assert (learner.latents, learner.representation, learner.scenario) == (ppo.latents, ppo.representation,
                                                                              "corr_corr")
        assert dict(learner.options)["train_max_steps"] == dict(ppo.options)["train_max_steps"]
        assert learner.final_seeds == ppo.final_seeds and learner.timesteps == 40.96 * ppo.timesteps

def test_unknown_agent_and_preset_name_the_valid_ones():
    with pytest.raises(ValueError, match=r"agent\(s\) \['dqm'\] unknown; choose from .*linear_q.*report_at_once"):
        StudyConfig(name="x", agents=("dqm",))
    with pytest.raises(ValueError, match="preset 'thesis_d' is unknown; choose one of .*thesis_a1.*compare"):
        preset("thesis_d")
    with pytest.raises(ValueError, match="representation 'ego_x' is unknown"):
        StudyConfig(name="x", agents=("linear_q",), representations=("ego_x",))
    with pytest.raises(ValueError, match="agent_options names 'dqn'"):
        StudyConfig(name="x", agents=("linear_q",), agent_options={"dqn": {}})
    with pytest.raises(ValueError, match="learning_episodes must be a positive integer"):
        StudyConfig(name="x", agents=("linear_q",), learning_episodes=-5)


def test_changed_config_in_an_existing_folder_is_refused(tmp_path):
    run_study(StudyConfig(**TINY), tmp_path, backend="serial", quiet=True)
    with pytest.raises(ValueError, match="holds a different config"):
        run_study(StudyConfig(**{**TINY, "seeds": (0, 1)}), tmp_path, backend="serial", quiet=True)


def test_a_folder_written_before_a_defaulted_field_existed_resumes(tmp_path):
    config = StudyConfig(**TINY)
    folder = run_study(config, tmp_path, backend="serial", quiet=True)
    old = json.loads((folder / "config.json").read_text())
    del old["budget"], old["block_steps"]
    (folder / "config.json").write_text(json.dumps(old, sort_keys=True, indent=2) + "\n")
    run_study(config, tmp_path, backend="serial", quiet=True)  # not refused, nothing recomputed
    with pytest.raises(ValueError, match="holds a different config"):
        run_study(config.replace(budget="steps"), tmp_path, backend="serial", quiet=True)


def test_a_step_budget_is_the_same_for_every_learner(tmp_path):
    config = StudyConfig(
        name="steps", agents=("linear_q", "tabular_q", "seek"), representations=("ego_0", "bins_2"),
        grids=((2, 2),), seeds=(0, 1), test_episodes=5, max_steps=50, budget="steps",
        timesteps=900, block_steps=400,
    )
    folder = run_study(config, tmp_path, backend="serial", quiet=True)
    tests = pd.read_csv(folder / "tests.csv")
    learners = tests[tests.agent != "seek"]
    last = learners[learners.block == learners.block.max()]
    assert set(last.learning_steps) == {900} and sorted(set(learners.block)) == [1, 2, 3]
    assert len(set(last.learning_episodes)) > 1  # the same steps, different episode counts
    with pytest.raises(ValueError, match="budget must be one of episodes, steps"):
        config.replace(budget="minutes")


def test_parts_of_a_preset_are_ranked_together(tmp_path):
    from studies.figures import draw_combined
    from studies.summary import combine

    folders = [run_study(StudyConfig(**{**TINY, "name": f"part{n}", "grids": ((n, n),)}), tmp_path,
                         backend="serial", quiet=True, summarise=summarise) for n in (2, 3)]
    combine(folders, tmp_path / "both")
    aggregate = pd.read_csv(tmp_path / "both" / "aggregate.csv", keep_default_na=False, na_values=[""])
    assert set(aggregate["agent"]) == {"report_at_once/per part/na", "seek/per part/na"}
    assert set(aggregate["tasks"]) == {2} and set(aggregate["runs"]) == {3}
    assert set(aggregate["ci_over"]) == {"runs < 5"} and aggregate["ci_low"].isna().all()
    summary = pd.read_csv(tmp_path / "both" / "summary.csv")
    assert sorted(set(summary["rows"])) == [2, 3] and len(summary) == 4
    # Seek beats reporting at once on both grids, so it improves on it in every pairing.
    poi = aggregate[aggregate["metric"] == "p_improvement"].set_index(["agent", "other"])["estimate"]
    assert poi[("seek/per part/na", "report_at_once/per part/na")] == 1.0
    assert len(pd.read_csv(tmp_path / "both" / "scores.csv")) == 2 * 2 * 3  # agents x grids x runs
    # Every row has the expected return given the readings, so its aggregates are drawn too.
    assert [p.name for p in draw_combined(tmp_path / "both")] == [
        "aggregate.png", "profiles.png", "improvement.png",
        "aggregate_expected.png", "profiles_expected.png", "improvement_expected.png"]


def test_an_agent_two_parts_ran_on_the_same_setting_is_ranked_once(tmp_path):
    """Parts of different presets can hold the same reference policy on the same setting (the
    ``compare_full_parts`` ranking): `combine` counts its runs once, and refuses parts whose
    copies of it differ."""
    from studies.summary import combine

    first = run_study(StudyConfig(**{**TINY, "name": "first"}), tmp_path, backend="serial", quiet=True,
                      summarise=summarise)
    second = run_study(StudyConfig(**{**TINY, "name": "second", "agents": ("seek",)}), tmp_path, backend="serial",
                       quiet=True, summarise=summarise)
    combine([first, second], tmp_path / "both")
    scores = pd.read_csv(tmp_path / "both" / "scores.csv")
    assert sorted(scores.groupby("agent").size().items()) == [("report_at_once", 3), ("seek", 3)]  # not 6 of seek
    assert len(pd.read_csv(tmp_path / "both" / "summary.csv")) == 2
    summary = pd.read_csv(second / "summary.csv")
    summary.loc[0, "mean_return_mean"] += 1.0  # a copy of seek that another run of it would not give
    summary.to_csv(second / "summary.csv", index=False)
    with pytest.raises(ValueError, match="hold different rows of agent=seek"):
        combine([first, second], tmp_path / "refused")
    # Renamed in one part (`studies.presets.ASSEMBLED_RENAMES`), the two are two agents, each whole.
    combine([first, second], tmp_path / "renamed", renames={"second": {"seek": "seek_second"}})
    scores = pd.read_csv(tmp_path / "renamed" / "scores.csv")
    assert sorted(scores.groupby("agent").size().items()) == [("report_at_once", 3), ("seek", 3), ("seek_second", 3)]
    renamed = pd.read_csv(tmp_path / "renamed" / "summary.csv").set_index("agent")
    assert renamed.loc["seek_second", "mean_return_mean"] == renamed.loc["seek", "mean_return_mean"] + 1.0
    with pytest.raises(ValueError, match="renames names third, not among the parts"):
        combine([first, second], tmp_path / "refused", renames={"third": {"seek": "seek_third"}})
    with pytest.raises(ValueError, match="renames names dqn, which .*second does not hold"):
        combine([first, second], tmp_path / "refused", renames={"second": {"dqn": "dqn_second"}})
    with pytest.raises(ValueError, match="no finished study"):
        combine([first, tmp_path / "absent"], tmp_path / "refused")


def test_a_ranking_across_parts_names_each_part_s_view_and_its_variants_alike():
    """Linear Q on each grid's view and its ``+t`` variant is two agents across the grids, not
    one per view; an agent a part ran on two unrelated views keeps their names."""
    from studies.summary import _part_views

    runs = pd.DataFrame({"agent": ["linear_q", "linear_q", "dqn", "dqn", "seek", "linear_q"],
                         "representation": ["ego_2", "ego_2+t", "ego_0", "ego_1", "belief_state", "ego_2"]})
    assert _part_views(runs).tolist() == ["per part", "per part+t", "ego_0", "ego_1", "per part", "per part"]


@pytest.mark.parametrize("final", [0, 25])
def test_a_deterministic_policys_runs_give_one_runs_interval_and_a_replay_gives_it_back(tmp_path, final):
    """Seek's three runs are copies of one run's episodes: its interval over episodes is that of
    the same study with one run (on the final bank where there is one). A committed folder (no
    tests.csv) gets it back by re-playing seek (`replay_summary`), whatever its summary.csv said."""
    import numpy as np

    from studies.summary import replay_summary

    config = StudyConfig(**{**TINY, "final_test_episodes": final})
    three = run_study(config, tmp_path, backend="serial", quiet=True, summarise=summarise)
    one = run_study(config.replace(name="one", seeds=(0,)), tmp_path, backend="serial", quiet=True,
                    summarise=summarise)
    intervals = [c for c in pd.read_csv(three / "summary.csv").columns if "_ci_" in c]
    seek = [pd.read_csv(f / "summary.csv").set_index("agent").loc["seek"] for f in (three, one)]
    assert (seek[0]["runs"], seek[1]["runs"], seek[0]["ci_over"]) == (3, 1, "episodes")
    assert seek[0]["mean_return_ci_high"] - seek[0]["mean_return_ci_low"] > 100
    pd.testing.assert_series_equal(seek[0][intervals], seek[1][intervals], check_names=False)
    written = pd.read_csv(three / "summary.csv")
    (three / "tests.csv").unlink()
    wrong = written.assign(**{c: np.where(written["agent"] == "seek", 0.0, written[c]) for c in intervals})
    wrong.to_csv(three / "summary.csv", index=False)
    replay_summary(three)
    pd.testing.assert_frame_equal(pd.read_csv(three / "summary.csv"), written)


def test_the_assembled_compare_full_ranking_holds_every_setting_of_compare_full():
    """``compare_full_parts`` ranks compare_full from the presets that ran it on 2 cores: together
    they hold each of its runs (agent, setting, options, budget, seed) once, and nothing else."""
    from studies.harness import _setting
    from studies.presets import ASSEMBLED, preset

    full = [_setting(spec) for part in preset("compare_full") for spec in part.runs()]
    parts = {_setting(spec) for name in ASSEMBLED["compare_full_parts"] for part in preset(name)
             for spec in part.runs()}
    assert len(set(full)) == len(full) == 9 * (1 + 4 * 5 + 4)  # settings x (linear Q, its seeds one job; 4 SB3
    # learners x 5 seeds; 4 reference policies)
    assert parts == set(full)


def test_the_assembled_reading_b_rankings_tell_the_two_linear_q_apart():
    """``compare_step_all_<grid>`` ranks compare_step's part of the grid with compare_step_learners'
    three: the linear Q of the 30-step deadline part is renamed (the thesis protocol's part runs
    linear Q under the same name, representation and gamma 1), and ``compare_step_all`` holds
    every grid's parts."""
    from studies.presets import assembled_parts, assembled_renames

    assert assembled_parts("compare_step_all_5x5") == ["compare_step_5x5", "compare_step_sb3_5x5",
                                                      "compare_step_linear_5x5", "compare_step_deadline_5x5"]
    assert assembled_renames("compare_step_all_5x5") == {
        "compare_step_deadline_5x5": {"linear_q": "linear_q_deadline30"}}
    assert set(assembled_parts("compare_step_all")) == {
        part for n in (3, 5, 10) for part in assembled_parts(f"compare_step_all_{n}x{n}")}
    with pytest.raises(ValueError, match="not an assembled ranking; choose one of compare_full_parts"):
        assembled_renames("compare_step_all_4x4")


def test_resume_skips_finished_runs(tmp_path, monkeypatch):
    config = StudyConfig(**TINY)
    folder = run_study(config, tmp_path, backend="serial", quiet=True)
    before = {p.name: p.stat().st_mtime_ns for p in (folder / "runs").glob("*.csv")}
    assert len(before) == len(config.runs()) == 2  # a deterministic policy plays all its seeds in one job
    victim = sorted(before)[0]
    (folder / "runs" / victim).unlink()
    calls = []
    import studies.harness as harness

    real = harness.execute_job
    monkeypatch.setattr(harness, "execute_job",
                        lambda spec, f, *rest: calls.append(spec.run_id) or real(spec, f, *rest))
    run_study(config, tmp_path, backend="serial", quiet=True)
    assert [f"{c}.csv" for c in calls] == [victim]
    after = {p.name: p.stat().st_mtime_ns for p in (folder / "runs").glob("*.csv")}
    assert {k: v for k, v in after.items() if k != victim} == {k: v for k, v in before.items() if k != victim}


def test_killed_study_resumes_to_the_same_bytes(tmp_path):
    """SIGKILL a study mid-way (a real kill, not an exception), resume it, compare with a clean run."""
    over = ["--set", 'agents=["random","report_at_once","seek","centre"]', "--set", "seeds=[0,1,2,3]",
            "--set", "test_episodes=40", "--backend", "serial", "--no-figures",
            "--allow-mixed"]  # edits others save to a shared working tree would refuse the resume
    clean = subprocess.run(_study_cli(tmp_path / "clean", *over), capture_output=True, text=True)
    assert clean.returncode == 0, clean.stderr
    runs = tmp_path / "killed" / "smoke" / "runs"
    proc = subprocess.Popen(_study_cli(tmp_path / "killed", *over), stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(runs.glob("*.csv"))) < 2:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 2 <= len(list(runs.glob("*.csv"))) < 14, "the kill must land mid-study"
    # 8 jobs of random (one per seed and grid), 6 of the deterministic policies (all 4 seeds each)
    lines = {"random": 1 + 40, "report_at_once": 1 + 4 * 40, "seek": 1 + 4 * 40, "centre": 1 + 4 * 40}
    for csv_file in runs.glob("*.csv"):  # every file that exists is complete
        text = csv_file.read_text()
        assert text.endswith("\n") and text.count("\n") == lines[csv_file.name.split("-")[0]]
    # A CSV whose meta the kill prevented does not count as finished: it runs again.
    from studies.run_files import run_problem

    finished = sum(run_problem(runs.parent, csv_file.stem) is None for csv_file in runs.glob("*.csv"))
    resumed = subprocess.run(_study_cli(tmp_path / "killed", *over), capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    for name in ("tests.csv", "summary.csv", "paired.csv"):
        assert (tmp_path / "killed" / "smoke" / name).read_bytes() == (tmp_path / "clean" / "smoke" / name).read_bytes()
    meta = json.loads((tmp_path / "killed" / "smoke" / "meta.json").read_text())
    assert meta["jobs_run_now"] == 14 - finished


def test_smoke_twice_gives_identical_csvs(tmp_path):
    """The CI smoke run, end to end (local process pool, figures included), twice."""
    for root in ("a", "b"):
        done = subprocess.run(_study_cli(tmp_path / root), capture_output=True, text=True)
        assert done.returncode == 0, done.stderr
    a, b = tmp_path / "a" / "smoke", tmp_path / "b" / "smoke"
    names = sorted(p.name for p in a.glob("*.csv"))
    assert names == ["aggregate.csv", "curves.csv", "episode.csv", "learning.csv", "paired.csv", "summary.csv",
                     "tests.csv"]
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert len(list((a / "figures").glob("*.png"))) >= 4
    tests = pd.read_csv(a / "tests.csv")
    assert set(tests["agent"]) == {"linear_q", "tabular_q", "report_at_once", "seek"}
    assert "actions" not in tests.columns and "actions" not in pd.read_csv(a / "learning.csv").columns
    # One trained-agent episode per learner job, which replays to its recorded return.
    from leak_env import LeakDetectionEnv

    traces = pd.read_csv(a / "episode.csv")
    assert sorted(traces["agent"]) == ["linear_q", "linear_q", "tabular_q", "tabular_q"]
    for _, trace in traces.iterrows():
        env = LeakDetectionEnv(rows=trace["rows"], cols=trace["cols"], scenario=trace["scenario"],
                               max_steps=json.loads((a / "config.json").read_text())["max_steps"])
        env.reset(seed=int(trace["episode_seed"]))
        returns = [env.step(int(action))[1] for action in str(trace["actions"]).split()]
        assert len(returns) == trace["length"] and sum(returns) == trace["return"]
    for meta_file in (a / "runs").glob("linear_q-*.meta.json"):  # one wall entry per block, not per row
        meta = json.loads(meta_file.read_text())
        learning = pd.read_csv(meta_file.with_name(meta["run_id"] + ".csv")).query("kind == 'learning'")
        assert sorted(meta["blocks_wall_s"]) == sorted(str(b) for b in learning["block"].unique())
        assert len(learning) > len(meta["blocks_wall_s"])  # the lanes' rows repeat each block's wall


def test_local_and_ray_backends_agree(tmp_path):
    pytest.importorskip("ray")
    import ray

    config = StudyConfig(**TINY)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        ray_folder = run_study(config, tmp_path / "ray", backend="ray", quiet=True, summarise=summarise)
    finally:
        ray.shutdown()
    local_folder = run_study(config, tmp_path / "local", backend="local", workers=2, quiet=True,
                             summarise=summarise)
    for name in ("tests.csv", "summary.csv"):
        assert (ray_folder / name).read_bytes() == (local_folder / name).read_bytes()


def test_study_folder_has_config_before_jobs(tmp_path, monkeypatch):
    import studies.harness as harness

    seen = []
    monkeypatch.setattr(harness, "run_jobs",
                        lambda jobs, *a: seen.extend((f / "config.json").exists() for _, f in jobs))
    monkeypatch.setattr(harness, "collect", lambda c, f: {"test": [], "learning": []})
    with pytest.raises(StudyStopped) as stopped:  # no run was written: combining finds no meta
        run_study(StudyConfig(**TINY), tmp_path, backend="serial", quiet=True)
    assert isinstance(stopped.value.__cause__, FileNotFoundError)
    assert seen == [True] * len(StudyConfig(**TINY).runs())
    assert StudyConfig.from_json(Path(tmp_path / "tiny" / "config.json").read_text()) == StudyConfig(**TINY)


def test_job_work_by_hand():
    """Runs x cells x env steps, a learning or test episode counted as 100 steps."""
    spec = StudyConfig(name="w", agents=("linear_q",), representations=("ego_0",), grids=((3, 3),),
                       seeds=(0, 1), learning_episodes=1000, block_episodes=500, test_episodes=10).runs()[0]
    # 2 runs x 9 cells x (1000 * 100 learning + 100 * (2 blocks + the block at 0) * 10 test)
    assert spec.work == 2 * 9 * (100_000 + 3_000)
    steps = spec.__class__(**{**spec.__dict__, "budget": "steps", "timesteps": 5000, "block_steps": 2500,
                              "learning_episodes": 0})
    assert steps.work == 2 * 9 * (5000 + 100 * 3 * 10)


def test_parts_run_in_one_pool_largest_first_write_what_they_write_alone(tmp_path, monkeypatch):
    import studies.harness as harness

    parts = [StudyConfig(**{**TINY, "name": "small"}),
             StudyConfig(**{**TINY, "name": "big", "grids": ((3, 3),), "seeds": (0, 1, 2, 3)})]
    alone = [run_study(p, tmp_path / "alone", backend="serial", quiet=True) for p in parts]
    calls = []
    real = harness.execute_job
    monkeypatch.setattr(harness, "execute_job", lambda spec, f, *rest: calls.append(spec) or real(spec, f, *rest))
    together = harness.run_studies(parts, tmp_path / "together", backend="serial", quiet=True)
    # Every job of the bigger study (more cells) was taken before any of the smaller one.
    assert [c.study for c in calls] == ["big"] * 2 + ["small"] * 2  # a job per policy: it plays every seed
    assert [c.work for c in calls] == sorted((c.work for c in calls), reverse=True)
    for a, b in zip(alone, together, strict=True):
        for name in ("tests.csv", "learning.csv"):
            assert (a / name).read_bytes() == (b / name).read_bytes()
        meta = json.loads((b / "meta.json").read_text())
        assert meta["studies_run_together"] == ["small", "big"] and meta["jobs_run_now"] == len(calls) - 2


def test_parts_run_together_refuse_a_shared_name_and_a_changed_later_part_first(tmp_path, monkeypatch):
    import studies.harness as harness

    a = StudyConfig(**{**TINY, "name": "a"})
    with pytest.raises(ValueError, match="distinct names"):
        harness.run_studies([a, a], tmp_path, backend="serial", quiet=True)
    b = StudyConfig(**{**TINY, "name": "b"})
    harness.run_studies([b], tmp_path, backend="serial", quiet=True)
    calls = []
    monkeypatch.setattr(harness, "execute_job", lambda spec, f, *rest: calls.append(spec))
    with pytest.raises(ValueError, match="different config"):
        harness.run_studies([a, b.replace(seeds=(0,))], tmp_path, backend="serial", quiet=True)
    assert calls == []  # the earlier part ran no job before the later one was refused


def test_a_setting_two_studies_share_runs_once_and_both_write_what_they_write_alone(tmp_path, monkeypatch):
    """The shared jobs run under the first study only; the second gets copies whose CSVs are
    byte-identical to running it alone; an interrupted copy is redone from the twin on resume."""
    import studies.harness as harness

    parts = [StudyConfig(**{**TINY, "name": "first", "agents": ("report_at_once",)}),
             StudyConfig(**{**TINY, "name": "second"})]  # adds seek; shares report_at_once
    alone = [run_study(p, tmp_path / "alone", backend="serial", quiet=True) for p in parts]
    calls = []
    real = harness.execute_job
    monkeypatch.setattr(harness, "execute_job", lambda spec, f, *rest: calls.append(spec) or real(spec, f, *rest))
    together = harness.run_studies(parts, tmp_path / "together", backend="serial", quiet=True)
    assert sorted((c.study, c.agent) for c in calls) == [("first", "report_at_once"), ("second", "seek")]
    for a, b in zip(alone, together, strict=True):
        for name in ("tests.csv", "learning.csv"):
            assert (a / name).read_bytes() == (b / name).read_bytes()
    second = json.loads((together[1] / "meta.json").read_text())
    assert (second["jobs_run_now"], second["jobs_copied_now"]) == (1, 1)
    shared = [s for s in parts[1].runs() if s.agent == "report_at_once"]
    meta = json.loads((together[1] / "runs" / f"{shared[0].run_id}.meta.json").read_text())
    assert meta["shared_with"].startswith("first/report_at_once-")
    # Resume after a copy was lost: copied again from the twin, nothing runs.
    (together[1] / "runs" / f"{shared[0].run_id}.csv").unlink()
    calls.clear()
    harness.run_studies(parts, tmp_path / "together", backend="serial", quiet=True)
    assert calls == []
    assert (together[1] / "tests.csv").read_bytes() == (alone[1] / "tests.csv").read_bytes()


def test_normalised_scores_use_the_ceiling_of_the_studys_reading(tmp_path):
    """Under reading B (latents="step") Gas becomes known: its ceiling is higher (about 79% right on
    3x3 against 43%), and a study's normalised scores must use its own reading's ceiling, else
    good reading-B policies score above 1."""
    from studies.summary import ceiling_return, study_latents

    assert ceiling_return(3, 3, "step") == pytest.approx(-1000 * (1 - 0.79), abs=10)
    assert ceiling_return(3, 3) == pytest.approx(-1000 * (1 - 0.427), abs=10)
    (tmp_path / "config.json").write_text(StudyConfig(name="b", agents=("seek",), latents="step").to_json())
    assert study_latents(tmp_path) == "step"
    assert study_latents(tmp_path / "missing") == "episode"


def test_summaries_carry_the_expected_return_beside_the_return(tmp_path):
    # Reporting at once declares a cell of the uniform belief, under Mother Nature's model too: its
    # expected return is -1000 * (1 - 1/9) in every episode, with no noise, whatever was declared.
    config = StudyConfig(name="expected", agents=("report_at_once", "seek"), grids=((3, 3),), seeds=(0, 1),
                         test_episodes=40, latents="step")
    folder = run_study(config, tmp_path, backend="serial", quiet=True, summarise=summarise)
    summary = pd.read_csv(folder / "summary.csv").set_index("agent")
    at_once = summary.loc["report_at_once"]
    assert at_once["mean_expected_return_mean"] == pytest.approx(-8000 / 9, abs=1e-3)
    assert at_once["mean_expected_return_ci_low"] == at_once["mean_expected_return_ci_high"] == pytest.approx(
        -8000 / 9, abs=1e-3)
    assert at_once["mean_return_ci_low"] < at_once["mean_return_ci_high"]  # the realised return stays noisy
    assert at_once["normalised_expected_score_mean"] == pytest.approx(0.0, abs=1e-6)  # report at once is 0
    tests = pd.read_csv(folder / "tests.csv")
    seek = tests[(tests["agent"] == "seek") & (tests["run_seed"] == 0)]["expected_return"].to_numpy()
    (pair,) = pd.read_csv(folder / "paired.csv").to_dict("records")
    assert (pair["agent_a"], pair["agent_b"]) == ("report_at_once/belief_state/na", "seek/belief_state/na")
    assert pair["expected_diff_mean"] == pytest.approx(-8000 / 9 - seek.mean(), abs=1e-3)
    assert pair["expected_holm_family"] == 1 and "diff_mean" in pair
    metrics = set(pd.read_csv(folder / "aggregate.csv")["metric"])
    assert {"iqm", "expected_iqm", "p_improvement", "expected_p_improvement"} <= metrics
    curves = pd.read_csv(folder / "curves.csv")
    assert curves[curves["agent"] == "report_at_once"]["mean_expected_return"].tolist() == pytest.approx(
        [-8000 / 9] * 2, abs=1e-3)


def test_a_study_not_on_a_terminal_prints_a_line_per_job_and_every_interval(tmp_path, monkeypatch, capsys):
    """Piped to a file or under CI a study printed nothing until it ended (hours for some presets)."""
    import studies.harness as harness

    monkeypatch.setattr(harness, "PROGRESS_INTERVAL_S", 0.05)
    real = harness.execute_job

    def slow(spec, folder, *rest):
        time.sleep(0.4)  # several intervals within the job
        return real(spec, folder, *rest)

    monkeypatch.setattr(harness, "execute_job", slow)
    config = StudyConfig(name="progress", agents=("seek", "report_at_once", "centre"), grids=((2, 2),),
                         test_episodes=5)
    run_study(config, tmp_path, backend="serial")
    lines = capsys.readouterr().err.splitlines()
    ids = [spec.run_id for spec in config.runs()]
    assert len(ids) == 3
    for n, run_id in enumerate(ids, 1):  # serial: the jobs end in their order
        assert any(run_id in line and f"{n} of 3 done" in line for line in lines), (run_id, lines)
    beats = [line for line in lines if "0 of 3 done" in line]
    assert beats and all("1 running" in line and "elapsed" in line for line in beats)
    assert any("ETA" in line for line in lines if "1 of 3 done" in line)
    run_study(config.replace(name="quiet"), tmp_path, backend="serial", quiet=True)
    assert capsys.readouterr().err == ""


def test_rows_without_an_expected_return_leave_it_out_of_every_table():
    from studies.summary import curves_table, paired_table

    rows = [dict(agent=a, representation="belief_state", gamma="na", rows=2, cols=2, scenario="corr_corr",
                 run_seed=0, block=0, learning_episodes=0, learning_steps=0, episode_seed=j, outcome="correct",
                 length=3, sense=1, move=1, **{"return": -2.0 - j},
                 expected_return=(None if (a, j) == ("seek", 1) else -100.0 - j))
            for a in ("seek", "wait") for j in range(3)]
    tests = pd.DataFrame(rows)
    assert "mean_expected_return" not in curves_table(tests)
    assert "expected_diff_mean" not in paired_table(tests)
    full = tests.assign(expected_return=tests["expected_return"].fillna(-101.0))
    assert "mean_expected_return" in curves_table(full) and "expected_diff_mean" in paired_table(full)


def test_compare_step_learners_runs_the_same_learners_on_every_grid_recurrent_ppo_apart_on_10x10():
    """10x10's RecurrentPPO is a part of its own (a sitting's worth of jobs), with the tuned
    references beside it; the grid's learners, their options (but the grid's learning deadline,
    `step_deadline`) and discounts are the other grids'."""
    from studies.presets import preset

    def learners(n):
        return {(p.name.rsplit("_", 1)[0], agent, json.dumps({k: v for k, v in p.agent_options.get(agent, {}).items()
                                                              if k != "train_max_steps"}, sort_keys=True), p.gammas)
                for p in preset(f"compare_step_learners_{n}x{n}") for agent in p.agents}

    big = preset("compare_step_learners_10x10")
    assert [p.name for p in big] == ["compare_step_sb3_10x10", "compare_step_rppo_10x10", "compare_step_linear_10x10",
                                     "compare_step_deadline_10x10"]
    assert big[1].agents[0] == "recurrent_ppo" and set(big[1].agents[1:]) == set(big[2].agents[1:])
    moved = {("compare_step_sb3" if part == "compare_step_rppo" else part, agent, options, gammas)
             for part, agent, options, gammas in learners(10)}
    assert moved == learners(5) == learners(3)
