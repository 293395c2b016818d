"""Command lines: `studies list` answers at once and agrees with the presets; every --help shows defaults."""

import importlib
import re
import subprocess
import sys

import numpy as np
import pytest

from leak_env.render import MARKS, render_ansi


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=120)


LISTING = """
import runpy, sys
sys.argv = ["studies", "list"]
try:
    runpy.run_module("studies", run_name="__main__")
except SystemExit as stop:
    assert not stop.code, stop.code
heavy = sorted(m for m in ("numba", "torch", "pandas", "scipy", "gymnasium", "leak_env.kernels") if m in sys.modules)
print("HEAVY", ",".join(heavy))
"""


def test_studies_list_is_fast_and_describes_every_preset():
    # "Fast" without a timed test: the listing imports none of the packages that take seconds
    # to load (numba, torch, ...); its wall time is measured in docs/performance.md.
    listed = _run("-c", LISTING)
    assert listed.returncode == 0, listed.stderr
    assert listed.stdout.splitlines()[-1] == "HEAVY ", listed.stdout.splitlines()[-1]
    done = _run("-m", "studies", "list")
    assert done.returncode == 0, done.stderr
    from studies.catalogue import CATALOGUE, budget_line
    from studies.presets import PRESETS

    assert list(CATALOGUE) == list(PRESETS)
    for name, parts in PRESETS.items():
        assert CATALOGUE[name].budget == budget_line(parts), name  # the listing's budget is the preset's
        line = next(ln for ln in done.stdout.splitlines() if ln.split()[0] == name)
        assert CATALOGUE[name].budget in line and "on 2 cores" in line


@pytest.mark.parametrize("command", [
    ("-m", "studies", "run", "--help"), ("-m", "studies", "animate", "--help"),
    ("-m", "baselines.reference_eval", "measure", "--help"), ("-m", "leak_env.demo", "--help"),
    ("-m", "thesis_agents", "run", "--help"),
])
def test_help_shows_defaults(command):
    done = _run(*command)
    assert done.returncode == 0, done.stderr
    assert "(default:" in done.stdout
    assert "start at" not in done.stdout  # the demo's episode does not run on --help


HELP_IMPORTS = """
import runpy, sys
sys.argv = [{module!r}, "--help"]
try:
    runpy.run_module({module!r}, run_name="__main__")
except SystemExit as stop:
    assert not stop.code, stop.code
print("TORCH", "torch" in sys.modules)
"""


@pytest.mark.parametrize("module", ["baselines.sb3_run", "baselines.tune"])
def test_sb3_help_answers_without_importing_torch(module):
    # Without a timed test: torch (and SB3) took about 4 of the 6 s of --help; the arguments
    # are parsed before the training loop's module is imported.
    done = _run("-c", HELP_IMPORTS.format(module=module))
    assert done.returncode == 0, done.stderr
    assert "usage: python -m " + module in done.stdout
    assert done.stdout.splitlines()[-1] == "TORCH False"


HELPS = [
    ("baselines.sb3_run",), ("baselines.tune",), ("baselines.imitation",), ("baselines.sb3_benchmark",),
    ("baselines.reference_eval", "measure"), ("leak_env.demo",), ("leak_env.benchmark",),
    ("thesis_agents.benchmark",), ("thesis_agents.cli", "run"),
    *[("studies.__main__", command) for command in ("run", "animate", "evaluate", "summarise", "figures")],
]


def _options(text: str) -> list[str]:
    """Each option's entry of a --help text: its flags, then its help (on the same or the next lines)."""
    entries = re.split(r"\n  (?=-)", text.split("\noptions:\n", 1)[1])
    return [entry.strip() for entry in entries if entry.strip()]


@pytest.mark.parametrize("command", HELPS, ids=" ".join)
def test_every_option_has_a_help_that_states_its_default_once(capsys, monkeypatch, command):
    """sb3_run showed "(default: the config file's, else 3) (default: None)"; imitation's --rows had no help."""
    module, *argv = command
    monkeypatch.setattr(sys, "argv", [module, *argv, "--help"])
    with pytest.raises(SystemExit) as stop:
        importlib.import_module(module).main()
    assert not stop.value.code
    options = _options(capsys.readouterr().out)
    assert options[0].startswith("-h, --help")
    for entry in options:
        # argparse puts the help two spaces after the flags, or on the lines below them
        assert "\n" in entry or re.search(r"\S {2,}\S", entry), f"no help: {entry}"
        assert entry.lower().count("default:") <= 1, " ".join(entry.split())


def test_reference_eval_help_prints_the_tuning_record():
    done = _run("-m", "baselines.reference_eval", "--help")
    assert done.returncode == 0 and "PLACEHOLDER" not in done.stdout
    assert "threshold=0.6 patience=6" in done.stdout


def test_ansi_legend_gives_each_character_one_meaning():
    belief = np.array([[0.1, 0.6], [0.2, 0.1]])
    text = render_ansi(belief, (0, 0), leak=(0, 1), declared=(0, 1))
    grid, legend = text.splitlines()[1:3], text.splitlines()[-1]
    assert "C" in grid[0] and "L" not in grid[0] and "D" not in grid[0]  # correct report: one mark
    shades = legend.split("'")[1]
    assert not set(shades) & set(MARKS)  # no shade is also a mark
    for mark, meaning in MARKS.items():
        assert f"{mark} {meaning}" in legend
    wrong = render_ansi(belief, (1, 1), leak=(0, 1), declared=(1, 0))
    assert "L" in wrong and "D" in wrong and "C" not in wrong.splitlines()[1]
