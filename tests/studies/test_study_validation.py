"""A study's config and command line are checked before any work: one-line errors, no config.json."""

from __future__ import annotations

import json

import pytest

from studies.__main__ import main
from studies.config import StudyConfig
from studies.harness import run_study

TINY = dict(name="tiny", agents=("report_at_once", "seek"), grids=((2, 2),), seeds=(0, 1),
            test_episodes=5, max_steps=30)


@pytest.mark.parametrize(("changes", "named"), [
    ({"seeds": (0, 0)}, "seeds"),  # doubled 240 of 480 rows silently
    ({"gammas": (1.0, 1)}, "gammas"),  # two jobs merged under one gamma
    ({"grids": ((3.7, 3),)}, "grids"),  # ran 3x3 silently
    ({"grids": ((2, 2), (2, 2))}, "grids"),
    ({"agents": ("seek", "seek")}, "agents"),
    ({"seeds": (-1,)}, "seeds"),
    ({"seeds": ("a",)}, "seeds"),
    ({"seeds": (1.5,)}, "seeds"),  # KeyError: 'run_seed' in a job
    ({"seeds": (True,)}, "seeds"),
    ({"learning_episodes": True}, "learning_episodes"),
    ({"gammas": (True,)}, "gammas"),
    ({"gammas": ("0.9",)}, "gammas"),
    ({"test_bank_start": -1}, "test_bank_start"),
    ({"test_bank_start": 2.5}, "test_bank_start"),
    ({"name": ".."}, "name"),  # wrote the study into the parent of the root
    ({"name": "."}, "name"),
    ({"agents": ("linear_q",), "agent_options": {"linear_q": {"alfa": 0.1}}}, "alfa"),
    ({"agents": ("linear_q",), "agent_options": {"linear_q": {"alpha": 5.0}}}, "alpha"),
    ({"agents": ("seek",), "agent_options": {"seek": {"bogus": 1}}}, "bogus"),
    ({"agents": ("random",), "agent_options": {"random": {"seed": 3}}}, "seed"),
    ({"agents": ("dqn",), "agent_options": {"dqn": {"learning_rat": 0.1}}}, "learning_rat"),
    ({"agents": ("dqn",), "agent_options": {"dqn": {"gamma": 0.5}}}, "gamma"),
    # elements of the wrong type: a list of agents, representations or scenarios holding a list was a
    # 31-line TypeError (unhashable type: 'list'), as were grids [3] and a list torch_arithmetic
    ({"agents": (("seek",),)}, "agents"),
    ({"representations": (["ego_0"],)}, "representations"),
    ({"scenarios": (["corr_corr"],)}, "scenarios"),
    ({"grids": (3,)}, "grids"),  # 'int' object is not iterable
    ({"seeds": ([0],)}, "seeds"),
    ({"gammas": ([1.0],)}, "gammas"),
    ({"torch_arithmetic": ["avx2"]}, "torch_arithmetic"),
    # integers the kernels and NumPy hold as int64 passed, then crashed the first job
    ({"max_steps": 2**64}, "max_steps"),
    ({"max_steps": 2**62}, "max_steps"),  # an int64, but more readings than soft_evidence takes
    ({"test_episodes": 2**64}, "test_episodes"),
    ({"learning_episodes": 2**63}, "learning_episodes"),
    ({"timesteps": 2**64}, "timesteps"),
    ({"block_episodes": 2**64}, "block_episodes"),
    ({"block_steps": 2**64}, "block_steps"),
    ({"final_test_episodes": 2**64}, "final_test_episodes"),
    ({"test_bank_start": 2**63}, "test_bank_start"),
    ({"test_bank_start": 2**63 - 3}, "test_bank_start"),  # the bank's last seed past int64
    ({"seeds": (2**32,)}, "seeds"),  # SB3 seeds NumPy's global generator, which takes 0..2**32 - 1
])
def test_bad_config_fields_are_refused_by_name(changes, named):
    with pytest.raises(ValueError, match=named) as refused:
        StudyConfig(**{**TINY, **changes})
    assert "\n" not in str(refused.value)


def test_the_largest_allowed_integers_are_accepted():
    from leak_env.core import MAX_COUNT

    StudyConfig(**{**TINY, "max_steps": MAX_COUNT // 5, "seeds": (0, 2**32 - 1), "test_bank_start": 2**63 - 5})


def test_valid_agent_options_are_accepted():
    StudyConfig(**{**TINY, "agents": ("linear_q", "seek", "dqn"),
                   "agent_options": {"linear_q": {"alpha": 0.005}, "seek": {"threshold": 0.5},
                                     "dqn": {"learning_rate": 0.001}}})


@pytest.mark.parametrize("text", ["{not json", '{"name": "tiny", "agents": ["seek"], "colour": 1}', "[]",
                                  '{"name": "tiny", "agents": [["seek"]]}'])
def test_a_bad_config_json_is_a_value_error_naming_the_file(tmp_path, text):
    (tmp_path / "tiny").mkdir()
    (tmp_path / "tiny" / "config.json").write_text(text)
    with pytest.raises(ValueError, match=r"config\.json"):
        run_study(StudyConfig(**TINY), tmp_path, backend="serial", quiet=True)


def _run(capsys, *argv):
    with pytest.raises(SystemExit) as stop:
        main(["run", "smoke", "--quiet", "--no-figures", *argv])
    err = capsys.readouterr().err.strip()
    return stop.value.code, err


@pytest.mark.parametrize(("argv", "named"), [
    (["--set", "seeds=[0,0]"], "seeds"),
    (["--set", "seeds=[1.5]"], "seeds"),
    (["--set", "grids=[[3.7,3]]"], "grids"),
    (["--set", "colour=1"], "colour"),
    (["--name", ".."], "name"),
    (["--workers", "-1"], "--workers"),
    (["--workers", "0"], "--workers"),
    (["--backend", "serial", "--address", "127.0.0.1:6379"], "--address"),
    (["--set", "max_steps=18446744073709551616"], "max_steps"),  # wrote config.json, then crashed the first job
    (["--set", 'agents=[["seek"]]'], "agents"),
    (["--part", "smoke_3x3"], "--part 'smoke_3x3' is not a part of smoke; choose from smoke"),
])
def test_bad_command_lines_are_one_line_errors_before_config_json(tmp_path, capsys, argv, named):
    code, err = _run(capsys, "--root", str(tmp_path), *argv)
    assert code == 2 and named in err
    assert len(err.splitlines()) == 1, err
    assert not any(tmp_path.rglob("config.json"))
    assert not (tmp_path / "smoke").exists()


def test_an_unknown_set_field_is_named_beside_every_field_there_is(tmp_path, capsys):
    """The one-line error already listed the fields; --help of --set did not say where they are documented."""
    import dataclasses

    code, err = _run(capsys, "--root", str(tmp_path), "--set", "max_stepz=3")
    assert code == 2 and len(err.splitlines()) == 1 and "max_stepz" in err
    assert all(f.name in err for f in dataclasses.fields(StudyConfig))
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert "studies/config.py (StudyConfig): name, agents," in help_text  # where the fields are documented


def test_a_study_file_runs_like_a_preset_and_is_validated_the_same(tmp_path, capsys):
    """``python -m studies run my_study.toml`` (or .json): one config or a list of parts."""
    toml = tmp_path / "my_study.toml"
    toml.write_text('name = "mine"\nagents = ["report_at_once", "seek"]\ngrids = [[2, 2]]\n'
                    'seeds = [0, 1]\ntest_episodes = 4\nmax_steps = 30\n')
    assert main(["run", str(toml), "--root", str(tmp_path / "out"), "--quiet", "--no-figures",
                 "--backend", "serial"]) == 0
    assert (tmp_path / "out" / "mine" / "tests.csv").read_text().count("\n") == 1 + 2 * 2 * 4
    parts = tmp_path / "parts.json"
    parts.write_text(json.dumps([{"name": "a", "agents": ["seek"], "grids": [[2, 2]], "test_episodes": 3},
                                 {"name": "b", "agents": ["report_at_once"], "test_episodes": 3}]))
    assert main(["run", str(parts), "--root", str(tmp_path / "out"), "--quiet", "--no-figures",
                 "--backend", "serial", "--set", "max_steps=20"]) == 0
    assert json.loads((tmp_path / "out" / "b" / "config.json").read_text())["max_steps"] == 20
    assert main(["run", str(parts), "--root", str(tmp_path / "one"), "--quiet", "--no-figures",
                 "--backend", "serial", "--part", "b"]) == 0  # a preset split over sittings
    assert sorted(f.name for f in (tmp_path / "one").iterdir()) == ["b"]
    capsys.readouterr()
    with pytest.raises(SystemExit):  # a part of a larger preset keeps its name, where rankings find it
        main(["run", str(parts), "--root", str(tmp_path / "one"), "--quiet", "--part", "b", "--name", "c"])
    assert "--name applies to one-part studies only" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"name": "bad", "agents": ["seek"], "seeds": [0, 0]}))
    with pytest.raises(SystemExit):
        main(["run", str(bad), "--root", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert "seeds" in err and "bad.json" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "out" / "bad").exists()
    with pytest.raises(SystemExit):
        main(["run", str(tmp_path / "missing.toml"), "--root", str(tmp_path / "out")])
    assert "missing.toml" in capsys.readouterr().err


def test_the_python_api_and_the_example_script(tmp_path):
    """``from studies import StudyConfig, run_study``; the example runs at a tiny budget."""
    import runpy

    import studies

    assert studies.StudyConfig is StudyConfig and studies.run_study is run_study
    namespace = runpy.run_path("studies/examples/my_study.py", run_name="not_main")
    folder = namespace["main"](root=tmp_path, tiny=True)
    assert folder == tmp_path / "my_study" and (folder / "summary.csv").exists()
    from studies.config import configs_from_file

    assert configs_from_file("studies/examples/my_study.toml") == [namespace["STUDY"]]  # the same study


def test_each_agent_runs_on_the_representations_it_can_read():
    """The SB3 learners' MLPs read belief_state (compare_belief) and the '+argmax' names
    (compare_argmax) as well as the continuous representations; linear Q reads only the
    compiled continuous ones, the reference policies only belief_state, and nobody but tabular Q
    a binned one."""
    config = StudyConfig(**{**TINY, "agents": ("ppo", "dqn", "linear_q", "tabular_q", "seek"),
                            "representations": ("ego_0", "belief_state", "ego_0+argmax", "bins_2")})
    reps: dict[str, set[str]] = {}
    for run in config.runs():
        reps.setdefault(run.agent, set()).add(run.representation)
    mlp = {"ego_0", "belief_state", "ego_0+argmax"}
    assert reps == {"ppo": mlp, "dqn": mlp, "linear_q": {"ego_0"}, "tabular_q": {"bins_2"}, "seek": {"belief_state"}}


def test_a_combined_preset_run_a_part_at_a_time_leaves_its_ranking_alone(tmp_path, monkeypatch):
    """``run compare --part compare_3x3`` runs that part only and hands the harness no ranking to write.

    A ranking of compare's three parts written from one of them would replace results/compare's
    ranking of all three; with every part named the ranking is written as without ``--part``.
    """
    import studies.harness

    calls = []

    def record(parts, root, *args):
        calls.append(([p.name for p in parts], args[-1]))  # the last argument: the combined ranking
        return [tmp_path / p.name for p in parts]

    monkeypatch.setattr(studies.harness, "run_studies", record)
    assert main(["run", "compare", "--root", str(tmp_path), "--quiet", "--no-figures",
                 "--part", "compare_3x3"]) == 0
    assert calls[-1][0] == ["compare_3x3"] and calls[-1][1] is None
    every = [a for name in ("compare_3x3", "compare_5x5", "compare_10x10") for a in ("--part", name)]
    assert main(["run", "compare", "--root", str(tmp_path), "--quiet", "--no-figures", *every]) == 0
    assert sorted(calls[-1][0]) == ["compare_10x10", "compare_3x3", "compare_5x5"]
    assert calls[-1][1] is not None and calls[-1][1].name == "compare"
    assert not (tmp_path / "compare").exists()  # nothing was run or written here
