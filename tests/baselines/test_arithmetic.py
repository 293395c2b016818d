"""`baselines.arithmetic`: torch's CPU arithmetic pinned before torch loads, and studies that record it."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from studies.config import StudyConfig


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)


def test_avx2_mode_sets_mkl_and_aten_before_torch_loads():
    done = _python(
        "import os\n"
        "from baselines.arithmetic import pin_torch_arithmetic\n"
        "print(pin_torch_arithmetic('avx2'))\n"
        "import torch\n"
        "print(os.environ['MKL_CBWR'], torch.backends.cpu.get_cpu_capability())\n")
    assert done.returncode == 0, done.stderr
    pinned, loaded = done.stdout.strip().splitlines()
    assert pinned == "{'MKL_CBWR': 'AVX2', 'ATEN_CPU_CAPABILITY': 'avx2'}"
    assert loaded == "AVX2 AVX2"  # ATen's dispatch took it (its default is AVX512 on AVX-512 CPUs)


def test_a_mode_torch_cannot_take_any_more_is_refused_in_one_line():
    done = _python("import torch\nfrom baselines.arithmetic import pin_torch_arithmetic\npin_torch_arithmetic('avx2')")
    assert done.returncode != 0
    assert "RuntimeError: torch_arithmetic 'avx2': torch is already loaded in this process" in done.stderr


def test_an_unknown_mode_names_the_field_and_the_choices():
    with pytest.raises(ValueError, match="torch_arithmetic must be one of default, avx2; got 'avx512'"):
        StudyConfig(name="t", agents=("ppo",), torch_arithmetic="avx512")


def test_the_mode_enters_the_sb3_runs_ids_only_and_default_keeps_every_id():
    base = StudyConfig(name="t", agents=("ppo", "seek", "linear_q"), timesteps=1000)
    pinned = base.replace(torch_arithmetic="avx2")
    before, after = ({r.agent: r.run_id for r in c.runs()} for c in (base, pinned))
    assert before["ppo"] != after["ppo"]
    assert before["seek"] == after["seek"] and before["linear_q"] == after["linear_q"]
    # "default" leaves the digest as it was before the field existed: committed folders keep their ids.
    assert base.runs()[0].torch_arithmetic == "default"
    assert json.loads(base.to_json())["torch_arithmetic"] == "default"


def test_a_pinned_study_records_its_mode_in_its_config_meta_and_runs(tmp_path):
    from studies.harness import run_study

    # One worker runs the SB3 job, which pins torch, then the reference policy's, which must not re-pin.
    config = StudyConfig(name="pinned", agents=("ppo", "seek"), torch_arithmetic="avx2", timesteps=256, test_episodes=5,
                         learning_episodes=0, agent_options={"ppo": {"n_envs": 4, "n_steps": 32, "batch_size": 64}})
    folder = run_study(config, tmp_path, backend="local", workers=1, quiet=True)
    assert json.loads((folder / "config.json").read_text())["torch_arithmetic"] == "avx2"
    assert json.loads((folder / "meta.json").read_text())["torch_arithmetic"] == "avx2"
    metas = {path.name.split("-")[0]: json.loads(path.read_text()) for path in (folder / "runs").glob("*.meta.json")}
    assert metas["ppo"]["torch_arithmetic"] == {
        "mode": "avx2", "environment": {"MKL_CBWR": "AVX2", "ATEN_CPU_CAPABILITY": "avx2"}}
    assert "torch_arithmetic" not in metas["seek"]
