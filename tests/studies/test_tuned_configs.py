"""`StudyConfig.tuned_configs`: the SB3 learners start from the tuned config of their grid and representation."""

from __future__ import annotations

import dataclasses
import json

import pytest

import studies.agents
from baselines.sb3_configs import DQNConfig, PPOConfig
from studies.config import StudyConfig


def _write(folder, name, config):
    (folder / name).write_text(json.dumps({"config": config.to_dict(), "source": "a test"}))


@pytest.fixture
def tuned(tmp_path, monkeypatch):
    monkeypatch.setattr(studies.agents, "TUNED_CONFIGS", tmp_path)
    _write(tmp_path, "ppo_3x3_ego_0.json", PPOConfig(n_steps=64, learning_rate=1e-4, net_arch=(32, 8), gamma=0.5))
    return tmp_path


BASE = dict(name="t", agents=("ppo", "seek"), representations=("ego_0",), grids=((3, 3),), timesteps=1000)


def test_runs_carry_the_tuned_values_and_the_study_overrides_them(tuned):
    runs = StudyConfig(**BASE, tuned_configs=True, agent_options={"ppo": {"n_steps": 32}}).runs()
    ppo = dict(next(r for r in runs if r.agent == "ppo").options)
    assert ppo["learning_rate"] == 1e-4 and ppo["net_arch"] == (32, 8)  # from the tuned file
    assert ppo["n_steps"] == 32  # agent_options win
    assert "gamma" not in ppo and "algo" not in ppo  # the study's gamma (1.0), not the file's 0.5
    assert next(r for r in runs if r.agent == "seek").options == ()  # reference policies: untouched


def test_a_tuned_study_is_the_study_with_those_options_written_out(tuned):
    """Same runs (so the same run ids and rows) as spelling the tuned values out in agent_options."""
    values = {k: v for k, v in dataclasses.asdict(PPOConfig(n_steps=64, learning_rate=1e-4, net_arch=(32, 8))).items()
              if k not in ("algo", "gamma")}
    explicit = StudyConfig(**BASE, agent_options={"ppo": values})
    assert StudyConfig(**BASE, tuned_configs=True).runs() == explicit.runs()
    assert StudyConfig(**BASE).runs() != explicit.runs()


def test_a_missing_tuned_config_names_the_file_and_the_command(tuned):
    with pytest.raises(ValueError, match=r"ppo_5x5_ego_0\.json does not exist; write it with python -m baselines.tune"):
        StudyConfig(**{**BASE, "grids": ((3, 3), (5, 5))}, tuned_configs=True)


def test_a_tuned_file_of_another_algorithm_is_refused(tuned):
    _write(tuned, "dqn_3x3_ego_0.json", PPOConfig())
    with pytest.raises(ValueError, match="holds a 'ppo' config, not 'dqn'"):
        StudyConfig(**{**BASE, "agents": ("dqn",)}, tuned_configs=True)
    _write(tuned, "dqn_3x3_ego_0.json", DQNConfig(batch_size=8))
    assert dict(StudyConfig(**{**BASE, "agents": ("dqn",)}, tuned_configs=True).runs()[0].options)["batch_size"] == 8


def test_a_tuned_file_recorded_for_another_setting_is_refused(tuned):
    record = {"config": PPOConfig().to_dict(), "env_kwargs": {"rows": 5, "cols": 5, "representation": "ego_0"}}
    (tuned / "ppo_3x3_ego_0.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match=r"was tuned on \{'rows': 5, 'cols': 5\}, not \{'rows': 3, 'cols': 3\}"):
        StudyConfig(**BASE, tuned_configs=True)


def test_tuned_configs_must_be_a_bool():
    with pytest.raises(ValueError, match="tuned_configs must be true or false"):
        StudyConfig(**BASE, tuned_configs="yes")


def test_the_committed_configs_load_as_options():
    """The files under baselines/configs/ (prob on 3x3 and 5x5) are what the study reads."""
    options = studies.agents.tuned_options("dqn", 5, 5, "prob")
    assert options["double_q"] is True and options["net_arch"] == (64, 64)


def test_compare_tuned_reads_30_trial_studies_of_compares_own_setting():
    """The tuned files of `compare_tuned` come from >= 30-trial studies on compare's grid,
    representation and env-step settings (DQN: 16 envs, one gradient step per 16 env steps)."""
    from studies.presets import PRESETS, TUNED_GRIDS

    compare = {part.grids[0]: part for part in PRESETS["compare"]}
    tuned = PRESETS["compare_tuned"]
    assert [part.grids[0] for part in tuned] == list(TUNED_GRIDS)
    for part in tuned:
        grid, rep = part.grids[0], part.representations[0]
        assert rep == compare[grid].representations[0] and part.tuned_configs
        for algo in ("dqn", "ppo"):
            record = json.loads(studies.agents.tuned_file(algo, *grid, rep).read_text())
            assert record["trials"] >= 30 and len(record["all_trials"]) == record["trials"]
            assert record["env_kwargs"]["scenario"] == "corr_corr"
            assert record["validation_seeds"]["start"] == 2_000_000  # the tuning bank, not the test bank
            settings = {k: v for k, v in compare[grid].agent_options[algo].items() if k != "train_max_steps"}
            assert record["base"] == settings
            assert {k: record["config"][k] for k in settings} == settings


def test_a_missing_tuned_file_fails_compare_tuned_alone(tmp_path, monkeypatch):
    """The presets are built at import; a missing tuned file must not break the presets that do
    not read it (the import would fail on the old eager build), and must be named where it is read."""
    import studies.presets

    monkeypatch.setattr(studies.agents, "TUNED_CONFIGS", tmp_path)  # an empty folder: no tuned file
    presets = studies.presets._Presets(studies.presets._presets())  # what the import builds
    assert list(presets) == list(studies.presets.PRESETS)
    assert [part.name for part in presets["compare"]] == ["compare_3x3", "compare_5x5", "compare_10x10"]
    with pytest.raises(ValueError, match=r"tuned_configs: .*dqn_3x3_ego_0\.json does not exist"):
        presets["compare_tuned"]


def test_ppo_bc_starts_from_ppos_tuned_file_and_keeps_its_warm_start(tuned):
    """The warm-started PPO reads PPO's tuned file; the tuned file (PPO's own fields) leaves its
    warm start as it is."""
    _write(tuned, "ppo_3x3_ego_0.json", PPOConfig(n_steps=64, learning_rate=1e-4))
    runs = StudyConfig(**{**BASE, "agents": ("ppo_bc",)}, tuned_configs=True).runs()
    options = dict(runs[0].options)
    assert options["learning_rate"] == 1e-4 and options["n_steps"] == 64
    assert options["warm_start_teacher"] == "seek" and options["warm_start_steps"] == 64_000


def test_a_tuned_file_without_the_later_fields_leaves_them_out_of_the_runs(tuned):
    """A tuned file written before the warm-start fields existed (the committed ones) gives the
    runs its own fields only, so their options, and so their run ids, stay what they were."""
    record = PPOConfig(n_steps=64).to_dict()
    for later in ("warm_start_teacher", "warm_start_steps", "warm_start_rounds", "warm_start_epochs"):
        del record[later]
    (tuned / "ppo_3x3_ego_0.json").write_text(json.dumps({"config": record}))
    options = dict(StudyConfig(**BASE, tuned_configs=True).runs()[0].options)
    assert options["n_steps"] == 64 and not any(k.startswith("warm_start") for k in options)


def test_ppo_scale_reads_its_own_tuned_file_not_ppos(tuned):
    """PPO on 1,024 envs was tuned at its scale (``ppo_scale_*.json``); the 16-env PPO file
    (the fixture's ``ppo_3x3_ego_0.json``) is not its."""
    _write(tuned, "ppo_scale_3x3_ego_0.json", PPOConfig(n_envs=1024, n_steps=32, batch_size=2048, learning_rate=2e-3))
    options = dict(StudyConfig(**{**BASE, "agents": ("ppo_scale",)}, tuned_configs=True).runs()[0].options)
    assert options["learning_rate"] == 2e-3 and options["n_steps"] == 32 and options["n_envs"] == 1024
    (tuned / "ppo_scale_3x3_ego_0.json").unlink()
    with pytest.raises(ValueError, match=r"ppo_scale_3x3_ego_0\.json does not exist; write it with python -m "
                                         r"baselines\.tune --algo ppo .* --base '\{\"n_envs\": 1024"):
        StudyConfig(**{**BASE, "agents": ("ppo_scale",)}, tuned_configs=True)


def test_the_committed_large_batch_configs_load_as_ppo_scales_options():
    """baselines/configs/ppo_scale_3x3_ego_0.json and _5x5_ego_2.json: 1,024 envs, tuned under reading B."""
    for grid, rep in (((3, 3), "ego_0"), ((5, 5), "ego_2")):
        record = json.loads(studies.agents.tuned_file("ppo_scale", *grid, rep).read_text())
        assert record["env_kwargs"]["latents"] == "step" and record["trials"] >= 30
        options = studies.agents.tuned_options("ppo_scale", *grid, rep)
        assert options["n_envs"] == 1024 and options["learning_rate"] == record["config"]["learning_rate"]


def test_compare_step_tuned_is_compare_step_with_the_tuned_large_batch_ppo():
    """Same banks, budget, references and pinned arithmetic as compare_step's part of its grid (its
    rows pair with them); PPO reads the tuned file, its learning deadline included."""
    from studies.presets import PRESETS

    step = {part.grids[0]: part for part in PRESETS["compare_step"]}
    for part in PRESETS["compare_step_tuned"]:
        base = step[part.grids[0]]
        assert part.replace(name=base.name, tuned_configs=False, agent_options=base.agent_options) == base
        ppo = next(r for r in part.runs() if r.agent == "ppo_scale")
        record = json.loads(studies.agents.tuned_file("ppo_scale", *part.grids[0], part.representations[0]).read_text())
        assert dict(ppo.options)["train_max_steps"] == record["config"]["train_max_steps"]
        assert dict(ppo.options)["learning_rate"] == record["config"]["learning_rate"]
