"""The committed results regenerate from today's code: one run seed of a committed thesis-learner
setting is re-run and its learning rows must equal the committed ones, byte for byte.

The committed CSVs were written by earlier versions of the kernels, so this ties today's code to
the published numbers: the learners' float64 arithmetic (the rows hold mean returns and weight
norms to the last digit: summing the TD update's features in another order fails it), the
random streams and every decision. A change of the belief in its last bit that moves no
decision (features are float32) passes; the bit-identity of such changes is checked against
the previous kernel when they are made. A lane's rows do not depend on the other lanes, so one
seed of a batched job is enough.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from studies.config import StudyConfig
from studies.harness import read_csv, run_study

RESULTS = Path(__file__).resolve().parents[2] / "results"


@pytest.mark.parametrize(("part", "changes"), [
    ("quick_thesis", dict(representations=("ego_2",), grids=((5, 5),))),
    # A wrong sensor model: its beliefs go through the log-space path within tens of steps.
    ("compare_5x5", dict(scenarios=("wrong_corr",))),
])
def test_a_committed_linear_q_run_regenerates(tmp_path, part, changes):
    committed = StudyConfig.from_json((RESULTS / part / "config.json").read_text())
    config = committed.replace(agents=("linear_q",), seeds=(0,), **changes)
    folder = run_study(config, tmp_path, backend="serial", quiet=True)
    ours = read_csv(folder / "learning.csv")
    spec = config.runs()[0]
    theirs = [r for r in read_csv(RESULTS / part / "learning.csv")
              if r["agent"] == "linear_q" and r["run_seed"] == "0" and r["scenario"] == spec.scenario
              and r["representation"] == spec.representation and r["rows"] == str(spec.rows)]
    assert len(ours) == len(theirs) >= 2
    for a, b in zip(ours, theirs, strict=True):
        assert {k: v for k, v in a.items() if k in b} == {k: b[k] for k in a if k in b}


@pytest.mark.parametrize(("part", "representation", "gamma"), [
    ("thesis_a2_2x2", "ego_0", 1.0),
    ("thesis_a2_3x3", "prob", 0.99),
    ("thesis_step_a2_2x2", "ego_0", 0.99),  # reading B
    ("thesis_step_a2_3x3", "entropy", 1.0),
])
def test_block_1_of_a_committed_thesis_configuration_regenerates(tmp_path, part, representation, gamma):
    """The first learning block (5,000 episodes) of run seed 0 gives the committed row exactly:
    cheap enough to cover both readings and both gammas."""
    committed = StudyConfig.from_json((RESULTS / part / "config.json").read_text())
    config = committed.replace(agents=("linear_q",), representations=(representation,), gammas=(gamma,),
                               seeds=(0,), learning_episodes=committed.block_episodes)
    ours = read_csv(run_study(config, tmp_path, backend="serial", quiet=True) / "learning.csv")
    theirs = [r for r in read_csv(RESULTS / part / "learning.csv")
              if r["agent"] == "linear_q" and r["run_seed"] == "0" and r["representation"] == representation
              and float(r["gamma"]) == gamma and r["block"] == "1"]
    assert len(ours) == len(theirs) == 1
    assert {k: v for k, v in ours[0].items() if k in theirs[0]} == {k: theirs[0][k] for k in ours[0] if k in theirs[0]}
