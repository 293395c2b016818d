"""The compare protocol: SB3 tests at exact env steps in a study, the final bank, kept models."""

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from studies import StudyConfig, run_study
from studies.summary import FINAL_BANK, block_rows, last_block, summarise

pytest.importorskip("stable_baselines3")

ENV = dict(grids=((3, 3),), max_steps=40, test_episodes=4, final_test_episodes=9)
DQN = {"learning_starts": 50, "buffer_size": 1_000, "batch_size": 16, "target_update_interval": 50,
       "net_arch": [16], "n_envs": 4, "train_freq": 1, "gradient_steps": 1}
PPO = {"n_envs": 4, "n_steps": 16, "batch_size": 32, "n_epochs": 2, "net_arch": [16]}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    config = StudyConfig(
        name="steps", agents=("dqn", "ppo", "linear_q", "seek"), seeds=(3, 8), budget="steps", timesteps=192,
        block_steps=64, agent_options={"dqn": DQN, "ppo": PPO}, keep_models=True, **ENV,
    )
    return config, run_study(config, tmp_path_factory.mktemp("final"), backend="serial", quiet=True,
                             summarise=summarise)


def _tests(folder):
    return pd.read_csv(folder / "tests.csv", low_memory=False)


def test_every_learner_is_tested_at_the_same_env_steps(study):
    _, folder = study
    tests = _tests(folder)
    for (agent, seed), rows in tests[tests.agent != "seek"].groupby(["agent", "run_seed"]):
        blocks = rows[rows["bank"] != FINAL_BANK]
        assert sorted(set(blocks.learning_steps)) == [64, 128, 192], (agent, seed)
        assert sorted(set(blocks.block)) == [1, 2, 3]


def test_every_agent_plays_the_final_bank_after_its_last_block(study):
    config, folder = study
    tests = _tests(folder)
    final = tests[tests["bank"] == FINAL_BANK]
    start = config.test_bank_start
    for (agent, seed, greedy), rows in final.groupby(["agent", "run_seed", tests["deterministic"].astype(str)]):
        assert list(rows.episode_seed) == list(range(start, start + 9)), (agent, seed, greedy)
        learner = agent != "seek"
        assert set(rows.block) == ({3} if learner else {0}) and set(rows.learning_steps) == ({192} if learner else {0})
    # The final bank holds the block bank: seek-and-sense (deterministic) plays its first episodes alike.
    seek = tests[(tests.agent == "seek") & (tests.run_seed == 3)]
    block, bank = seek[seek["bank"] != FINAL_BANK], seek[seek["bank"] == FINAL_BANK]
    assert len(block) == 4
    for column in ("return", "length", "outcome", "sense", "move"):
        assert list(block[column]) == list(bank[column][:4]), column


def test_the_tables_rank_on_the_final_bank_and_the_curves_keep_the_blocks(study):
    _, folder = study
    tests, summary = _tests(folder), pd.read_csv(folder / "summary.csv")
    final = tests[tests["bank"] == FINAL_BANK]
    for agent in ("linear_q", "dqn", "seek"):
        by_hand = final[final.agent == agent].groupby("run_seed")["return"].mean().mean()
        row = summary[summary.agent == agent].iloc[0]
        assert row["mean_return_mean"] == pytest.approx(by_hand, rel=1e-5), agent
    assert set(pd.read_csv(folder / "paired.csv")["episodes"]) == {9}
    curves = pd.read_csv(folder / "curves.csv")
    assert set(curves["bank"]) == {"block", FINAL_BANK}
    assert set(block_rows(curves)["episodes"]) == {4}
    # From the committed curves alone (no tests.csv) a run is ranked on its final bank too.
    ranked = last_block(curves)
    assert set(ranked["bank"]) == {FINAL_BANK} and set(ranked["episodes"]) == {9}


def test_a_kept_model_reloads_and_replays_its_final_rows(study):
    from studies.evaluate import evaluate_kept, kept_run

    _, folder = study
    tests = _tests(folder)
    greedy = tests[(tests["bank"] == FINAL_BANK) & (tests["deterministic"].astype(str) != "False")]
    columns = ["return", "length", "outcome", "sense", "move"]
    differs = False
    for agent in ("dqn", "ppo", "linear_q"):
        spec = kept_run(folder, agent, 3, 3, "corr_corr", 3)
        assert spec.run_id.startswith(f"{agent}-") and 3 in spec.seeds
        recorded = greedy[(greedy.agent == agent) & (greedy.run_seed == 3)][columns].reset_index(drop=True)
        replayed = pd.DataFrame(evaluate_kept(folder, spec, 3))[columns]
        pd.testing.assert_frame_equal(replayed, recorded, check_dtype=False)
        # The other run seed's model plays differently: the check can tell models apart.
        other = kept_run(folder, agent, 3, 3, "corr_corr", 8)
        differs |= not pd.DataFrame(evaluate_kept(folder, other, 8))[columns].equals(replayed)
    assert differs


def test_a_missing_model_is_a_clear_error(study, tmp_path):
    from studies.evaluate import kept_run, load_predictor

    config, folder = study
    spec = kept_run(folder, "dqn", 3, 3, "corr_corr", 8)
    with pytest.raises(ValueError, match=r"holds seed8\.zip"):
        load_predictor(folder, spec, 3)  # seed 3's model is another job's
    with pytest.raises(ValueError, match="no learner job with agent qrdqn; the study has dqn, linear_q, ppo"):
        kept_run(folder, "qrdqn", 3, 3, "corr_corr", 3)
    with pytest.raises(ValueError, match=r"has no run seed 5; its run seeds are \[3, 8\]"):
        kept_run(folder, "ppo", 3, 3, "corr_corr", 5)
    bare = run_study(config.replace(name="bare", keep_models=False, agents=("linear_q",), agent_options={}), tmp_path,
                     backend="serial", quiet=True)
    with pytest.raises(ValueError, match="the study kept no models"):
        load_predictor(bare, kept_run(bare, "linear_q", 3, 3, "corr_corr", 3), 3)


def test_the_evaluate_command_prints_the_runs_row_and_refuses_clearly(study):
    _, folder = study
    command = [sys.executable, "-m", "studies", "evaluate", str(folder), "--agent", "dqn", "--grid", "3x3",
               "--scenario", "corr_corr", "--seed", "3", "--episodes", "5"]
    done = subprocess.run(command, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    tests = _tests(folder)
    mine = tests[(tests.agent == "dqn") & (tests.run_seed == 3) & (tests["bank"] == FINAL_BANK)][:5]
    assert f"return {np.mean(mine['return']):.1f}" in done.stdout and "5 episodes" in done.stdout
    bad = subprocess.run(command[:-6] + ["--grid", "4x4", "--scenario", "corr_corr", "--seed", "3"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "no learner job with grid 4x4; the study has 3x3" in bad.stderr
    bad = subprocess.run(command[:-2] + ["--episodes", "10"], capture_output=True, text=True)
    assert bad.returncode == 2 and "episodes must be an integer in [1, 9]" in bad.stderr


def test_bad_final_bank_and_keep_models_values_name_the_field():
    with pytest.raises(ValueError, match="final_test_episodes must be an integer >= 0"):
        StudyConfig(name="x", agents=("seek",), final_test_episodes=-1)
    with pytest.raises(ValueError, match="keep_models must be true or false"):
        StudyConfig(name="x", agents=("seek",), keep_models="yes")
    from thesis_agents import Protocol

    with pytest.raises(ValueError, match="final_test_episodes"):
        Protocol(final_test_episodes=-3)


def test_ppo_bc_starts_from_seeks_play_is_tested_before_it_learns_and_its_model_reloads(tmp_path):
    """``ppo_bc``: its jobs record the warm start's options (seek, and the study's steps), every row
    the demonstration steps played (not learning steps), block 0 tests the clone before PPO learns,
    and the kept model replays its final rows."""
    from studies.evaluate import evaluate_kept, kept_run

    config = StudyConfig(name="bc", agents=("ppo_bc",), seeds=(3,), budget="steps", timesteps=64, block_steps=64,
                         agent_options={"ppo_bc": {**PPO, "warm_start_steps": 300, "warm_start_rounds": 1}},
                         keep_models=True, **ENV)
    (spec,) = config.runs()
    assert dict(spec.options)["warm_start_teacher"] == "seek" and dict(spec.options)["warm_start_steps"] == 300
    folder = run_study(config, tmp_path, backend="serial", quiet=True, summarise=summarise)
    tests = _tests(folder)
    blocks = tests[tests["bank"] != FINAL_BANK]
    assert sorted(set(blocks.block)) == [0, 1] and sorted(set(blocks.learning_steps)) == [0, 64]
    assert set(tests.warm_start_steps) == {tests.warm_start_steps.iloc[0]} and tests.warm_start_steps.iloc[0] >= 300
    assert set(pd.read_csv(folder / "summary.csv").agent) == {"ppo_bc", "ppo_bc_sampled"}
    greedy = tests[(tests["bank"] == FINAL_BANK) & (tests["deterministic"].astype(str) != "False")]
    columns = ["return", "length", "outcome", "sense", "move"]
    replayed = pd.DataFrame(evaluate_kept(folder, kept_run(folder, "ppo_bc", 3, 3, "corr_corr", 3), 3))[columns]
    pd.testing.assert_frame_equal(replayed, greedy[columns].reset_index(drop=True), check_dtype=False)


def test_ppo_bc_options_override_its_defaults_and_bad_ones_are_named():
    base = dict(name="bc", agents=("ppo_bc",), seeds=(0,), budget="steps", timesteps=64, block_steps=64, **ENV)
    (spec,) = StudyConfig(**base, agent_options={"ppo_bc": {"warm_start_teacher": "infotaxis"}}).runs()
    assert dict(spec.options)["warm_start_teacher"] == "infotaxis" and dict(spec.options)["warm_start_steps"] == 64_000
    with pytest.raises(ValueError, match=r"agent_options\['ppo_bc'\]: warm_start_teacher and warm_start_steps go"):
        StudyConfig(**base, agent_options={"ppo_bc": {"warm_start_teacher": ""}})
    with pytest.raises(ValueError, match=r"agent_options\['ppo_bc'\]: warm_start_teacher 'wat' is not a deterministic"):
        StudyConfig(**base, agent_options={"ppo_bc": {"warm_start_teacher": "wat"}})


def test_warm_started_run_seeds_beyond_the_demonstration_banks_are_refused_before_any_job():
    """A warm start numbers its demonstration episodes by run seed (0..9999); the config says so
    at once, for ppo_bc and for plain PPO given a teacher, and leaves other agents' seeds alone."""
    base = dict(name="bc", budget="steps", timesteps=64, block_steps=64, **ENV)
    StudyConfig(**base, agents=("ppo_bc",), seeds=(0, 9999))
    StudyConfig(**base, agents=("ppo", "seek"), seeds=(10_000,))
    with pytest.raises(ValueError, match=r"seeds \[10000\] are too large for ppo_bc.*must be 0\.\.9999"):
        StudyConfig(**base, agents=("seek", "ppo_bc"), seeds=(1, 10_000))
    with pytest.raises(ValueError, match=r"seeds \[12345\] are too large for ppo,"):
        StudyConfig(**base, agents=("ppo",), seeds=(12_345,),
                    agent_options={"ppo": {"warm_start_teacher": "seek", "warm_start_steps": 300}})
