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
