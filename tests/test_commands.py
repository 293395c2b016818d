"""The README's commands run (the demo episode, the benchmark in its quick form), and the command
lines refuse bad arguments before any work."""

import subprocess
import sys

import pytest

from leak_env import demo


def test_demo_episode_prints_an_ending(capsys):
    demo.show_episode(seed=3)
    out = capsys.readouterr().out
    assert "outcome " in out and "declared" in out
    assert out.count("\n|") >= 6  # two rendered 3x3 grids


def test_the_demo_shows_its_episode_and_times_the_envs_only_when_asked(capsys, monkeypatch):
    import leak_env.benchmark

    timed = []
    monkeypatch.setattr(leak_env.benchmark, "main", lambda argv=None: timed.append(argv))
    demo.main(["--seed", "3"])
    assert "outcome " in capsys.readouterr().out and timed == []
    demo.main(["--seed", "3", "--benchmark", "--quick"])
    assert timed == [["--quick"]]


def test_benchmark_quick_prints_every_figure():
    out = subprocess.run(
        [sys.executable, "-m", "leak_env.benchmark", "--quick"], capture_output=True, text=True, check=True
    ).stdout
    assert out.count("steps/s") == 12  # 3 grids x (single, vector) x (full, lean info)
    assert out.count("batch 1024") == 6
    assert out.count("goal: ") == 3 and "peak resident memory" in out


def test_thesis_benchmark_quick_prints_every_configuration():
    from thesis_agents.benchmark import CONFIGS

    out = subprocess.run(
        [sys.executable, "-m", "thesis_agents.benchmark", "--quick"], capture_output=True, text=True,
        check=True,
    ).stdout
    assert out.count("us CPU per env-step") == len(CONFIGS)
    assert "10x10 ego_5" in out and "tabular" in out


# ---------------------------------------------------------------- bad arguments, refused before any work


def _refused(capsys, main, argv, named, monkeypatch=None, module=None, work=None):
    """``main(argv)`` exits 2 (or returns 2) naming ``named``, without calling ``work`` of ``module``."""
    if module is not None:
        monkeypatch.setattr(module, work, lambda *a, **k: (_ for _ in ()).throw(AssertionError("work started")))
    try:
        code = main(argv)
    except SystemExit as stop:
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2 and named in err, err
    assert "Traceback" not in err
    return err


@pytest.mark.parametrize(("argv", "named"), [
    (["--out", "{tmp}/missing/rows.csv"], "--out"),  # trained fully, then lost every row
    (["--out", "{tmp}"], "--out"),  # a directory
    (["--threads", "0"], "--threads"),
    (["--threads", "100000"], "--threads"),
    (["--latents", "B"], "--latents"),
])
def test_thesis_run_refuses_bad_arguments_before_learning(tmp_path, capsys, monkeypatch, argv, named):
    import thesis_agents.cli as cli

    argv = [a.format(tmp=tmp_path) for a in argv]
    _refused(capsys, cli.main, ["run", "--learning-episodes", "10", "--block", "10", *argv], named,
             monkeypatch, cli, "run_lanes")


@pytest.mark.parametrize(("argv", "named"), [
    (["--timesteps", "0"], "--timesteps"),  # ran 100,000 steps
    (["--timesteps", "-10"], "--timesteps"),  # "ran -10 steps" with rc 0
    (["--seed", "-1"], "--seed"),
    (["--set", "learning_rate"], "--set"),
    (["--set", "learning_rat=0.1"], "learning_rat"),
    (["--set", "learning_rate=[1"], "--set"),
    (["--eval-every", "0"], "--eval-every"),
    (["--test-episodes", "0"], "--test-episodes"),
    (["--rows", "0"], "rows"),
])
def test_sb3_run_refuses_bad_arguments_before_training(capsys, monkeypatch, argv, named):
    pytest.importorskip("stable_baselines3")
    import baselines.sb3_agents as sb3_agents
    import baselines.sb3_run as sb3_run

    _refused(capsys, sb3_run.main, ["--algo", "dqn", *argv], named, monkeypatch, sb3_agents, "train_and_evaluate")


def test_sb3_run_refuses_a_missing_config_file(tmp_path, capsys, monkeypatch):
    pytest.importorskip("stable_baselines3")
    import baselines.sb3_agents as sb3_agents
    import baselines.sb3_run as sb3_run

    _refused(capsys, sb3_run.main, ["--config", str(tmp_path / "nope.json")], "--config", monkeypatch, sb3_agents,
             "train_and_evaluate")


@pytest.mark.parametrize(("argv", "named"), [
    (["--trials", "0"], "--trials"),  # "No trials are completed yet"
    (["--validation-episodes", "0"], "--validation-episodes"),  # KeyError: True
    (["--timesteps", "0"], "--timesteps"),
    (["--out", "{tmp}"], "--out"),
    (["--base", "[1]"], "--base"),  # not an object
    (["--base", '{"n_env": 16}'], "--base"),  # no such field
    (["--base", '{"n_envs": 0}'], "--base"),  # out of range
    (["--base", "{n_envs: 16}"], "--base"),  # not JSON
])
def test_tune_refuses_bad_arguments_before_any_trial(tmp_path, capsys, monkeypatch, argv, named):
    pytest.importorskip("optuna")
    import baselines.sb3_agents as sb3_agents
    import baselines.tune as tune

    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "best.json")]
    _refused(capsys, tune.main, ["--algo", "dqn", *argv], named, monkeypatch, sb3_agents, "train_and_evaluate")


def test_tune_starts_every_trial_from_base_and_records_it(tmp_path, monkeypatch):
    """``--base`` fields reach every trial's config (trial 0 is the base itself) and the record."""
    pytest.importorskip("optuna")
    import json

    import baselines.sb3_agents as sb3_agents
    import baselines.tune as tune

    configs = []

    def fake_run(config, env_kwargs, seeds, run_seed, timesteps, **kwargs):
        configs.append(config)
        return [{"kind": "test", "block": 1, "deterministic": True, "return": -float(len(configs))}]

    monkeypatch.setattr(sb3_agents, "train_and_evaluate", fake_run)
    out = tmp_path / "best.json"
    tune.main(["--algo", "dqn", "--trials", "3", "--base", '{"n_envs": 16, "train_freq": 1}', "--out", str(out)])
    assert [(c.n_envs, c.train_freq) for c in configs] == [(16, 1)] * 3
    assert configs[0] == tune.CONFIGS["dqn"](n_envs=16, train_freq=1)
    record = json.loads(out.read_text())
    assert record["base"] == {"n_envs": 16, "train_freq": 1}
    assert record["validation_mean_return"] == -1.0 and record["config"]["n_envs"] == 16


def test_large_batch_ppo_is_tuned_by_the_expected_return_in_its_own_space(tmp_path, monkeypatch):
    """With 1,024 envs PPO's trials sample 16-step-like rollouts and minibatches of thousands, score
    the episodes by their expected return, and run the env of the reading asked for."""
    pytest.importorskip("optuna")
    import json

    import baselines.sb3_agents as sb3_agents
    import baselines.tune as tune

    seen = []

    def fake_run(config, env_kwargs, seeds, run_seed, timesteps, **kwargs):
        seen.append((config, env_kwargs))
        return [{"kind": "test", "block": 1, "deterministic": True, "return": -900.0,
                 "expected_return": -250.0 - len(seen)}]

    monkeypatch.setattr(sb3_agents, "train_and_evaluate", fake_run)
    out = tmp_path / "best.json"
    base = '{"n_envs": 1024, "n_steps": 16, "batch_size": 4096, "n_epochs": 4, "train_max_steps": 100}'
    tune.main(["--algo", "ppo", "--trials", "4", "--base", base, "--score", "expected_return", "--latents", "step",
               "--out", str(out)])
    assert all(c.n_envs == 1024 and c.n_steps in (8, 16, 32) and c.batch_size in (1024, 2048, 4096, 8192)
               and c.train_max_steps in (50, 100, 150) for c, _ in seen)
    assert {kw["latents"] for _, kw in seen} == {"step"}
    record = json.loads(out.read_text())
    assert record["validation_mean_return"] == -251.0  # trial 0 (the base) scored by its expected return
    assert record["score"] == "expected_return" and record["config"]["n_steps"] == 16


@pytest.mark.parametrize(("module", "prog", "default"), [
    ("baselines.sb3_run", "python -m baselines.sb3_run", "(default: 2000)"),
    ("baselines.tune", "python -m baselines.tune", "(default: 30)"),
])
def test_sb3_run_and_tune_help_names_the_command_and_shows_defaults(capsys, module, prog, default):
    """Their usage lines said ``sb3_run.py`` / ``tune.py``, and --help showed no defaults."""
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("optuna")
    import importlib

    with pytest.raises(SystemExit):
        importlib.import_module(module).main(["--help"])
    out = capsys.readouterr().out
    assert out.startswith(f"usage: {prog} ") and default in out


def test_tune_defaults_are_the_trials_and_budget_of_the_documented_commands():
    """The READMEs tune with ``--trials 30 --timesteps 51200``; the defaults were 10 trials of 50,000 steps."""
    import re
    from pathlib import Path

    from baselines.tune import build_parser

    defaults = build_parser().parse_args(["--algo", "dqn", "--out", "best.json"])
    root = Path(__file__).resolve().parents[1]
    stated = []
    for doc in (root / "README.md", root / "baselines" / "configs" / "README.md"):
        for line in doc.read_text().splitlines():
            if "--trials" in line:  # a tune command (no other command has --trials)
                found = re.findall(r"--(trials|timesteps) (\d+)", line)
                stated += [(doc.name, flag, int(value)) for flag, value in found]
    assert {flag for _, flag, _ in stated} == {"trials", "timesteps"}, stated
    # Every documented study runs the default 30 trials; compare_tuned's budget is the default one
    # (the large-batch PPO's 2,097,152 env steps a trial is a budget of its own, stated with it).
    assert all(value == defaults.trials for _, flag, value in stated if flag == "trials"), stated
    assert ("README.md", "timesteps", defaults.timesteps) in stated, stated


@pytest.mark.parametrize("latents", ["episode", "step"])
def test_thesis_run_passes_the_latents_reading_to_the_env(capsys, monkeypatch, latents):
    """``--latents step`` (reading B) reaches the learners' env; there was no way to choose it."""
    import thesis_agents.cli as cli
    from leak_env import LeakDetectionEnv

    seen = {}

    def fake_lanes(config, env_kwargs, seeds, protocol, threads):
        seen.update(env_kwargs)
        return iter(())

    monkeypatch.setattr(cli, "run_lanes", fake_lanes)
    chosen = [] if latents == "episode" else ["--latents", latents]
    assert cli.main(["run", "--learning-episodes", "10", "--block", "10", *chosen]) == 0
    assert seen["latents"] == latents and f"latents {latents}" in capsys.readouterr().out
    assert LeakDetectionEnv(**seen).tables.latents_per_step is (latents == "step")
