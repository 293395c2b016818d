"""The README's commands run: the demo episode and the benchmark (in its quick form)."""

import subprocess
import sys

from leak_env import demo


def test_demo_episode_prints_an_ending(capsys):
    demo.show_episode(seed=3)
    out = capsys.readouterr().out
    assert "outcome " in out and "declared" in out
    assert out.count("\n|") >= 6  # two rendered 3x3 grids


def test_benchmark_quick_prints_every_figure():
    out = subprocess.run(
        [sys.executable, "-m", "leak_env.benchmark", "--quick"], capture_output=True, text=True, check=True
    ).stdout
    assert out.count("steps/s") == 6
    assert out.count("batch 1024") == 3
    assert "peak resident memory" in out


def test_thesis_benchmark_quick_prints_every_configuration():
    from thesis_agents.benchmark import CONFIGS

    out = subprocess.run(
        [sys.executable, "-m", "thesis_agents.benchmark", "--quick"], capture_output=True, text=True,
        check=True,
    ).stdout
    assert out.count("us CPU per env-step") == len(CONFIGS)
    assert "10x10 ego_5" in out and "tabular" in out
