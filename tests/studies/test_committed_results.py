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

from leak_env.core import contamination_tables
from studies.config import StudyConfig
from studies.harness import read_csv, run_study

RESULTS = Path(__file__).resolve().parents[2] / "results"

# The results were committed on an AVX-512 machine, whose NumPy computes the contamination
# table's 0.2 ** 2 one ulp below the correctly rounded value. Where NumPy computes it otherwise
# (an AVX2 CPU), the beliefs differ in their last bit, a rare learning decision flips, and the
# guarantee is the same numbers within the committed intervals, not the same bytes
# (docs/developing.md): the byte-for-byte checks apply to machines of the committing type only.
SAME_ARITHMETIC = contamination_tables(1.0, 0.2, 3)[0][2] != 0.2**2
same_machine_type = pytest.mark.skipif(
    not SAME_ARITHMETIC, reason="NumPy on this CPU builds the tables in another last bit than the committing "
    "machine (AVX-512); byte identity is guaranteed on that machine type only (docs/developing.md)")


@pytest.mark.parametrize(("part", "changes"), [
    ("quick_thesis", dict(representations=("ego_2",), grids=((5, 5),))),
    # A wrong sensor model: its beliefs go through the log-space path within tens of steps. The
    # first two of its ten blocks (a block's rows do not depend on the blocks after it), no final bank.
    ("compare_5x5", dict(scenarios=("wrong_corr",), timesteps=51_200, final_test_episodes=0)),
    # The learners' options beyond the thesis (the ablation), one reading each.
    ("ablation_deadline_step", dict(grids=((3, 3),), gammas=(1.0,))),
    ("ablation_double_q_episode", dict(grids=((2, 2),), gammas=(1.0,))),
    ("ablation_evidence_step", dict(grids=((3, 3),), gammas=(1.0,))),
])
@same_machine_type
def test_a_committed_linear_q_run_regenerates(tmp_path, part, changes):
    committed = StudyConfig.from_json((RESULTS / part / "config.json").read_text())
    options = {k: v for k, v in committed.agent_options.items() if k == "linear_q"}
    config = committed.replace(agents=("linear_q",), seeds=(0,), agent_options=options, **changes)
    folder = run_study(config, tmp_path, backend="serial", quiet=True)
    ours = read_csv(folder / "learning.csv")
    spec = config.runs()[0]
    blocks = {r["block"] for r in ours}
    theirs = [r for r in read_csv(RESULTS / part / "learning.csv")
              if r["agent"] == "linear_q" and r["run_seed"] == "0" and r["scenario"] == spec.scenario
              and r["representation"] == spec.representation and r["rows"] == str(spec.rows)
              and float(r["gamma"]) == spec.gamma and r["block"] in blocks]
    assert len(ours) == len(theirs) >= 2
    for a, b in zip(ours, theirs, strict=True):
        assert {k: v for k, v in a.items() if k in b} == {k: b[k] for k in a if k in b}


def _thesis_configurations() -> list[tuple[str, str, str, str, float]]:
    """Every committed thesis configuration (part, agent, representation, scenario, gamma), from
    the parts' learning.csv: each is a setting of 10 runs whose run seed 0 block 1 is re-run."""
    found = set()
    for path in sorted(RESULTS.glob("thesis_*/learning.csv")):
        for r in read_csv(path):
            if r["run_seed"] == "0" and r["block"] == "1":
                found.add((path.parent.name, r["agent"], r["representation"], r["scenario"], float(r["gamma"])))
    return sorted(found)


CONFIGURATIONS = _thesis_configurations()
# The 5x5 parts cost 5-9 s a configuration and the 10x10 ones about 50: CI re-runs one setting of
# each 5x5 part (at both gammas), chosen for the code path it takes (a wrong sensor model: the
# log-space belief; ego_full: the widest 5x5 features); ``--runslow`` re-runs every configuration
# (about 11 minutes on 2 cores).
LARGE_IN_CI = {
    ("thesis_b_models", "linear_q", "ego_2", "wrong_corr"), ("thesis_b_reps", "linear_q", "ego_full", "corr_corr"),
    ("thesis_step_b_models", "linear_q", "ego_2", "wrong_corr"),
    ("thesis_step_b_models", "linear_q", "ego_1", "corr_soft"),
    ("thesis_step_b_reps", "linear_q", "ego_full", "corr_corr"),
}


def _is_slow(part: str, setting: tuple) -> bool:
    config = StudyConfig.from_json((RESULTS / part / "config.json").read_text())
    large = any(rows * cols > 9 for rows, cols in config.grids)
    return large and (part, *setting) not in LARGE_IN_CI


def test_every_committed_thesis_part_has_both_gammas():
    parts = {c[0] for c in CONFIGURATIONS}
    assert len(parts) >= 9
    for part in parts:
        settings = {c[1:4] for c in CONFIGURATIONS if c[0] == part}
        for setting in settings:
            assert {c[4] for c in CONFIGURATIONS if c[0] == part and c[1:4] == setting} == {0.99, 1.0}, (part, setting)


@pytest.mark.parametrize(("part", "agent", "representation", "scenario", "gamma"), [
    pytest.param(*c, id="-".join(map(str, c)), marks=[pytest.mark.slow] if _is_slow(c[0], c[1:4]) else [])
    for c in CONFIGURATIONS
])
@same_machine_type
def test_block_1_of_every_committed_thesis_configuration_regenerates(tmp_path, part, agent, representation,
                                                                      scenario, gamma):
    """The first learning block (5,000 or 10,000 episodes) of run seed 0 gives the committed row
    exactly, for every committed configuration, both readings and both gammas: a drift of the
    code (or a CPU that computes differently, docs/developing.md) cannot pass unseen. One test
    episode per block keeps it cheap: the learning row does not depend on the test block."""
    committed = StudyConfig.from_json((RESULTS / part / "config.json").read_text())
    config = committed.replace(agents=(agent,), representations=(representation,), scenarios=(scenario,),
                               gammas=(gamma,), seeds=(0,), learning_episodes=committed.block_episodes,
                               test_episodes=1)
    ours = read_csv(run_study(config, tmp_path, backend="serial", quiet=True) / "learning.csv")
    theirs = [r for r in read_csv(RESULTS / part / "learning.csv")
              if r["agent"] == agent and r["run_seed"] == "0" and r["representation"] == representation
              and r["scenario"] == scenario and float(r["gamma"]) == gamma and r["block"] == "1"]
    assert len(ours) == len(theirs) == 1
    assert {k: v for k, v in ours[0].items() if k in theirs[0]} == {k: theirs[0][k] for k in ours[0] if k in theirs[0]}


def _skip_unless_recorded_cpu(part: str) -> None:
    """Skip where this CPU's model or flags differ from those ``results/<part>/meta.json`` records."""
    import json

    from studies.provenance import code_provenance

    meta = json.loads((RESULTS / part / "meta.json").read_text())
    # A study resumed by other code (mixed) records each run's provenance; its runs share one CPU here.
    recorded = meta["provenance"] or next(iter(meta["provenance_per_run"].values()))
    cpus = {(p["cpu_model"], p["cpu_flags"]) for p in (meta["provenance_per_run"] or {}).values()}
    if len(cpus) > 1:
        pytest.skip(f"{part}'s runs were made on several CPUs")
    here = code_provenance()
    if (here["cpu_model"], here["cpu_flags"]) != (recorded["cpu_model"], recorded["cpu_flags"]):
        pytest.skip(f"{part} was committed on {recorded['cpu_model']!r} with other CPU flags")


def test_a_committed_sb3_job_regenerates_on_the_recorded_cpu(tmp_path):
    """SB3 rows depend on torch's CPU kernels as well: on a CPU of the model and flags that
    ``quick_sb3/meta.json`` records, its PPO job on 3x3 gives the committed learning rows and
    curves byte for byte. (Elsewhere torch may compute differently; README, Reproducibility.)"""
    from studies.summary import curves_table, load_all_tests

    _skip_unless_recorded_cpu("quick_sb3")
    committed = StudyConfig.from_json((RESULTS / "quick_sb3" / "config.json").read_text())
    config = committed.replace(agents=("ppo",), grids=((3, 3),), seeds=(0,))  # the job's first run
    folder = run_study(config, tmp_path, backend="serial", quiet=True)
    ours = curves_table(load_all_tests(folder)).to_csv(index=False, float_format="%.6g").splitlines()
    theirs = (RESULTS / "quick_sb3" / "curves.csv").read_text().splitlines()
    mine = [line for line in theirs[1:]  # greedy and sampled test actions (README, Baselines)
            if line.split(",")[0] in ("ppo", "ppo_sampled") and line.split(",")[3:7] == ["3", "3", "corr_corr", "0"]]
    assert ours[0] == theirs[0] and len(ours) - 1 == len(mine) >= 4
    assert ours[1:] == mine
    learning = [r for r in read_csv(RESULTS / "quick_sb3" / "learning.csv")
                if r["agent"] == "ppo" and r["rows"] == "3" and r["run_seed"] == "0"]
    assert read_csv(folder / "learning.csv") == learning


PPO_JOBS = [
    pytest.param("compare_tuned_3x3", "ppo", id="compare_tuned_3x3-ppo"),
    pytest.param("compare_soft_3x3", "ppo", id="compare_soft_3x3-ppo"),
    pytest.param("compare_rppo_3x3", "recurrent_ppo", id="compare_rppo_3x3-recurrent_ppo", marks=pytest.mark.slow),
    pytest.param("compare_rppo_5x5", "recurrent_ppo", id="compare_rppo_5x5-recurrent_ppo", marks=pytest.mark.slow),
    pytest.param("compare_belief_3x3", "ppo", id="compare_belief_3x3-ppo"),
    pytest.param("compare_argmax_3x3", "ppo", id="compare_argmax_3x3-ppo"),
    pytest.param("compare_bc_3x3", "ppo_bc", id="compare_bc_3x3-ppo_bc"),
    pytest.param("compare_rppo_models_3x3", "recurrent_ppo", id="compare_rppo_models_3x3-recurrent_ppo",
                 marks=pytest.mark.slow),
    pytest.param("compare_step_sb3_3x3", "ppo", id="compare_step_sb3_3x3-ppo"),
    pytest.param("compare_step_sb3_5x5", "ppo", id="compare_step_sb3_5x5-ppo"),
]
"""Committed (part, PPO learner) jobs that are re-run: on 3x3, PPO tuned (baselines/configs/
ppo_3x3_ego_0.json) under corr_corr on an Intel Xeon, PPO's defaults under corr_soft and on
belief_state and on ego_0+argmax, PPO warm-started from seek's play (its warm start re-run too),
and RecurrentPPO's under corr_corr, corr_soft and wrong_corr on an AMD EPYC with AVX2;
RecurrentPPO's on 5x5 too (its blocks take one to two minutes); PPO under reading B with its
100-step learning deadline and torch's arithmetic pinned (`compare_step_sb3_3x3`, AVX2), and on 5x5
with its 150-step deadline (`compare_step_sb3_5x5`, AVX-512)."""


@pytest.fixture(scope="module")
def ppo_block_1(tmp_path_factory):
    """(part, agent) -> that PPO learner's job, run seed 0, first test block (25,600 env steps;
    the constant schedules of PPO and RecurrentPPO make the first block of a shorter run the
    same), under the part's first scenario, re-run here once: (folder, its curve lines as the
    committed curves.csv writes them)."""
    from studies.summary import curves_table, load_all_tests

    done: dict[tuple[str, str], tuple[Path, list[str]]] = {}

    def run(part: str, agent: str) -> tuple[Path, list[str]]:
        if (part, agent) not in done:
            committed = StudyConfig.from_json((RESULTS / part / "config.json").read_text())
            options = {k: v for k, v in committed.agent_options.items() if k == agent}
            config = committed.replace(agents=(agent,), seeds=(0,), timesteps=committed.block_steps,
                                       final_test_episodes=0, agent_options=options,
                                       scenarios=committed.scenarios[:1])
            # A part that pins torch's arithmetic runs in a fresh worker: this process's torch
            # may be loaded already, under another mode (`baselines.arithmetic`).
            pinned = dict(backend="local", workers=1) if config.torch_arithmetic != "default" else {}
            folder = run_study(config, tmp_path_factory.mktemp(part), **{"backend": "serial", **pinned}, quiet=True)
            done[part, agent] = folder, curves_table(load_all_tests(folder)).to_csv(
                index=False, float_format="%.6g").splitlines()
        return done[part, agent]
    return run


def _first_scenario(part: str) -> str:
    """The first scenario of a committed part (the one `ppo_block_1` re-runs)."""
    return StudyConfig.from_json((RESULTS / part / "config.json").read_text()).scenarios[0]


def _committed_block(part: str, agent: str, block: str) -> dict[str, dict[str, str]]:
    """Run seed -> the committed curve row of ``agent`` at ``block`` (200 episodes) in ``part``,
    under its first scenario."""
    scenario = _first_scenario(part)
    return {r["run_seed"]: r for r in read_csv(RESULTS / part / "curves.csv")
            if r["agent"] == agent and r["block"] == block and r["bank"] == "block" and r["scenario"] == scenario}


def _prediction_half_width(runs) -> float:
    """Half-width of the 99% prediction interval of one more run drawn like ``runs`` (Student t)."""
    import numpy as np
    from scipy.stats import t as student_t

    return float(student_t.ppf(0.995, runs.size - 1) * runs.std(ddof=1) * np.sqrt(1 + 1 / runs.size))


@pytest.mark.parametrize(("part", "agent"), PPO_JOBS)
def test_a_committed_ppo_job_lands_in_the_committed_spread_on_any_cpu(ppo_block_1, part, agent):
    """What is guaranteed on another CPU (README, Reproducibility): the same numbers within the
    committed intervals. Torch's kernels may train another policy there, as another run seed
    would, so the re-run's sampled-PPO test return after block 1 must lie in the 99% prediction
    interval of one more run drawn like the 5 committed runs (Student t, n = 5: mean +- t(0.995,
    4) s sqrt(1 + 1/5)). The interval is narrower than the distance to a policy that learned
    nothing (report at once), so a learner that fails to learn fails the test."""
    import numpy as np

    _, curves = ppo_block_1(part, agent)
    header = curves[0].split(",")
    ours = [dict(zip(header, line.split(","), strict=True)) for line in curves[1:]]
    ours = [r for r in ours if r["agent"] == f"{agent}_sampled" and r["block"] == "1"]
    assert len(ours) == 1
    runs = np.array([float(r["mean_return"]) for r in _committed_block(part, f"{agent}_sampled", "1").values()])
    assert runs.size == 5
    half = _prediction_half_width(runs)
    nothing = float(_committed_block(part, "report_at_once", "0")["0"]["mean_return"])  # the same 200 episodes
    assert abs(nothing - runs.mean()) > half, (nothing, runs.mean(), half)
    assert abs(float(ours[0]["mean_return"]) - runs.mean()) <= half, (ours[0]["mean_return"], runs.mean(), half)


@pytest.mark.parametrize(("part", "agent"), PPO_JOBS)
def test_a_committed_ppo_job_regenerates_on_the_recorded_cpu(ppo_block_1, part, agent):
    """The same re-run, byte for byte: the committed curve points and learning row, on a CPU of
    the model and flags the part's ``meta.json`` records."""
    _skip_unless_recorded_cpu(part)
    folder, ours = ppo_block_1(part, agent)
    ours = [ours[0], *(line for line in ours[1:] if line.split(",")[7] == "1")]  # a warm start's block 0 too
    # the committed curves have a ``bank`` column (block / final); a run without a final bank has none
    theirs = [line.split(",") for line in (RESULTS / part / "curves.csv").read_text().splitlines()]
    bank, scenario = theirs[0].index("bank"), _first_scenario(part)
    mine = [",".join(f for i, f in enumerate(line) if i != bank) for line in theirs
            if line is theirs[0] or (line[0] in (agent, f"{agent}_sampled") and line[5] == scenario and line[6] == "0"
                                     and line[7] == "1" and line[bank] == "block")]
    assert len(ours) == len(mine) == 3
    assert ours == mine
    ours_learning = read_csv(folder / "learning.csv")
    theirs_learning = [r for r in read_csv(RESULTS / part / "learning.csv")
                       if (r["agent"], r["scenario"], r["run_seed"], r["block"]) == (agent, scenario, "0", "1")]
    assert len(ours_learning) == len(theirs_learning) == 1
    # The committed file also has the columns of the part's other agents (linear Q's), empty here.
    extra = {k: v for k, v in theirs_learning[0].items() if k not in ours_learning[0] and k != "bank"}
    assert not any(extra.values()), extra
    assert ours_learning[0] == {k: theirs_learning[0][k] for k in ours_learning[0]}


QRDQN_PARTS = [pytest.param("compare_qrdqn_3x3", id="compare_qrdqn_3x3"),
               pytest.param("compare_wrong_qrdqn_3x3", id="compare_wrong_qrdqn_3x3")]
"""Committed parts whose QR-DQN run seed 0 is re-run whole (slow: about 2 minutes each), under
corr_corr and wrong_corr, both on an AMD EPYC with AVX2."""


@pytest.fixture(scope="module")
def qrdqn_run_0(tmp_path_factory):
    """part -> its QR-DQN, run seed 0, the whole run (its exploration schedule spans the whole
    budget, so a shorter run differs from the first block on), re-run here once: its curve rows."""
    import csv

    from studies.summary import curves_table, load_all_tests

    done: dict[str, list[dict[str, str]]] = {}

    def run(part: str) -> list[dict[str, str]]:
        if part not in done:
            committed = StudyConfig.from_json((RESULTS / part / "config.json").read_text())
            config = committed.replace(agents=("qrdqn",), seeds=(0,))
            folder = run_study(config, tmp_path_factory.mktemp(part), backend="serial", quiet=True)
            text = curves_table(load_all_tests(folder)).to_csv(index=False, float_format="%.6g")
            done[part] = [r for r in csv.DictReader(text.splitlines()) if r["agent"] == "qrdqn"]
        return done[part]
    return run


def _committed_qrdqn_rows(part: str) -> list[dict[str, str]]:
    return [r for r in read_csv(RESULTS / part / "curves.csv") if r["agent"] == "qrdqn"]


@pytest.mark.slow
@pytest.mark.parametrize("part", QRDQN_PARTS)
def test_a_committed_qrdqn_run_lands_in_the_committed_spread_on_any_cpu(qrdqn_run_0, part):
    """The re-run's final-bank return lies in the 99% prediction interval of the 5 committed
    runs' (which excludes report-at-once's: a learner that learns nothing fails)."""
    import numpy as np

    final = [r for r in qrdqn_run_0(part) if r["bank"] == "final"]
    assert len(final) == 1
    runs = np.array([float(r["mean_return"]) for r in _committed_qrdqn_rows(part) if r["bank"] == "final"])
    assert runs.size == 5
    half = _prediction_half_width(runs)
    nothing = [float(r["mean_return"]) for r in read_csv(RESULTS / part / "curves.csv")
               if r["agent"] == "report_at_once" and r["bank"] == "final"][0]
    assert abs(nothing - runs.mean()) > half, (nothing, runs.mean(), half)
    assert abs(float(final[0]["mean_return"]) - runs.mean()) <= half, (final[0]["mean_return"], runs.mean(), half)


@pytest.mark.slow
@pytest.mark.parametrize("part", QRDQN_PARTS)
def test_a_committed_qrdqn_run_regenerates_on_the_recorded_cpu(request, part):
    """The same re-run gives run seed 0's committed curve rows (every block and the final
    bank) byte for byte on a CPU of the model and flags the part's ``meta.json`` records."""
    _skip_unless_recorded_cpu(part)
    ours = request.getfixturevalue("qrdqn_run_0")(part)
    theirs = [r for r in _committed_qrdqn_rows(part) if r["run_seed"] == "0"]
    assert len(ours) == len(theirs) == 11  # the 10 test blocks and the final bank
    assert ours == theirs


@pytest.mark.slow
def test_a_committed_imitation_run_lands_in_the_committed_spread_on_any_cpu():
    """About 2 minutes: run seed 0 of ``results/imitation/seek_3x3_ego_0+t_rounds3.csv`` again
    (seek's 256,000 demonstration steps with 3 DAgger rounds, the 1,000-episode final bank). Torch
    may fit another clone on another CPU, so its return must lie in the 99% prediction interval of
    the 5 committed run seeds, which excludes report-at-once's expected -889 (a clone that learned
    nothing fails); seek's return on the bank does not depend on torch and must be the committed one."""
    import numpy as np

    from baselines.imitation import clone_row

    committed = read_csv(RESULTS / "imitation" / "seek_3x3_ego_0+t_rounds3.csv")
    assert len(committed) == 5 and {r["steps"] for r in committed} == {"256000"}
    ours = clone_row(3, 3, "ego_0+t", teacher="seek", steps=256_000, run_seed=0, episodes=1000, rounds=3)
    runs = np.array([float(r["clone_return"]) for r in committed])
    half = _prediction_half_width(runs)
    assert abs(-1000 * (1 - 1 / 9) - runs.mean()) > half, (runs.mean(), half)
    assert abs(ours["clone_return"] - runs.mean()) <= half, (ours["clone_return"], runs.mean(), half)
    assert ours["teacher_return"] == float(committed[0]["teacher_return"])


@pytest.mark.parametrize(("ranking", "settings"), [("compare_full_parts", 9), ("compare_step_all_3x3", 2),
                                                   ("compare_step_all_5x5", 2), ("compare_step_all_10x10", 2),
                                                   ("compare_step_all", 6)])
def test_a_committed_assembled_ranking_is_what_its_committed_parts_give(tmp_path, ranking, settings):
    """An assembled ranking (`studies.presets.ASSEMBLED`: ``results/compare_full_parts``, the
    presets that ran compare_full; ``results/compare_step_all_3x3``, every reading-B learner of the
    grid; ``results/compare_step_all``, of every grid, each agent on six settings) is `combine`
    of its committed parts, re-run here from their committed curves.csv (a part's tests.csv,
    where a study left one, is not committed): the same numbers (to 6 digits,
    as written: a bootstrap mean may differ in its last bit on another CPU), and every agent
    (name, representation, discount) on every setting once, five runs each."""
    import pandas as pd

    from studies.presets import assembled_parts, assembled_renames
    from studies.summary import combine

    combine([RESULTS / name for name in assembled_parts(ranking)], tmp_path / ranking, committed=True,
            renames=assembled_renames(ranking))
    for name in ("summary.csv", "aggregate.csv", "scores.csv"):
        ours, theirs = (pd.read_csv(folder / ranking / name, keep_default_na=False, na_values=[""])
                        for folder in (tmp_path, RESULTS))
        pd.testing.assert_frame_equal(ours, theirs, rtol=1e-5, obj=name)
    scores = pd.read_csv(RESULTS / ranking / "scores.csv")
    assert set(scores.groupby(["agent", "representation", "gamma"], dropna=False).size()) == {settings * 5}


@pytest.mark.parametrize(("study", "settings"), [("compare_step", 6), ("compare_scale", 3)])
def test_a_committed_combined_ranking_at_scale_is_what_its_committed_parts_give(tmp_path, study, settings):
    """``results/compare_step`` and ``results/compare_scale`` (combined presets,
    `studies.presets.COMBINED`) are `combine` of their three committed parts, from their committed
    curves.csv: the same numbers to 6 digits, and every agent on every setting (3 grids, x 2
    sensor models under reading B) of five runs."""
    import pandas as pd

    from studies.presets import preset
    from studies.summary import combine

    combine([RESULTS / part.name for part in preset(study)], tmp_path / study, committed=True)
    for name in ("summary.csv", "aggregate.csv", "scores.csv"):
        ours, theirs = (pd.read_csv(folder / study / name, keep_default_na=False, na_values=[""])
                        for folder in (tmp_path, RESULTS))
        pd.testing.assert_frame_equal(ours, theirs, rtol=1e-5, obj=name)
    scores = pd.read_csv(RESULTS / study / "scores.csv")
    assert set(scores.groupby("agent").size()) == {settings * 5}


@same_machine_type
def test_a_committed_tuned_reference_job_regenerates(tmp_path):
    """The tuned seek-and-sense of ``references_tuned_step`` on 3x3 corr_corr (its tuned file read
    again) gives the committed curve row, expected return included, byte for byte."""
    from studies.summary import curves_table, load_all_tests

    part = "references_tuned_step"
    committed = StudyConfig.from_json((RESULTS / part / "config.json").read_text())
    config = committed.replace(agents=("seek_tuned",), grids=((3, 3),), scenarios=("corr_corr",))
    folder = run_study(config, tmp_path, backend="serial", quiet=True)
    ours = curves_table(load_all_tests(folder)).to_csv(index=False, float_format="%.6g").splitlines()
    theirs = (RESULTS / part / "curves.csv").read_text().splitlines()
    mine = [line for line in theirs[1:] if line.split(",")[0] == "seek_tuned" and line.split(",")[3:6] == ["3", "3",
                                                                                                          "corr_corr"]]
    assert ours[0] == theirs[0] and "mean_expected_return" in ours[0]
    assert ours[1:] == mine and len(mine) == 1


SCALE_PARTS = [pytest.param("compare_step_3x3", id="compare_step_3x3"),
               pytest.param("compare_step_5x5", id="compare_step_5x5"),
               pytest.param("compare_step_10x10", id="compare_step_10x10"),
               pytest.param("compare_scale_3x3", id="compare_scale_3x3"),
               pytest.param("compare_scale_5x5", id="compare_scale_5x5"),
               pytest.param("compare_scale_10x10", id="compare_scale_10x10"),
               pytest.param("compare_step_tuned_3x3", id="compare_step_tuned_3x3"),
               pytest.param("compare_step_tuned_5x5", id="compare_step_tuned_5x5"),
               pytest.param("compare_step_expected_3x3", id="compare_step_expected_3x3"),
               pytest.param("compare_step_expected_5x5", id="compare_step_expected_5x5")]
"""Committed parts whose ``ppo_scale`` (PPO on 1,024 envs) is re-run for its first test block:
reading B on 3x3 (committed from an AMD EPYC with AVX-512), on 5x5 and on 10x10, reading A on
3x3, 5x5 and 10x10 (all five with AVX2), its tuned configs under B on 3x3 and 5x5 (AVX-512), and
the tuned ones learning on the expected reward on 3x3 and 5x5 (AVX-512)."""


@pytest.fixture(scope="module")
def ppo_scale_block_1(tmp_path_factory):
    """part -> its ppo_scale, run seed 0, first scenario, first test block (1,048,576 env steps,
    a minute or two: PPO's constant schedules make it the first block of the whole run), re-run
    once in a fresh worker (the study pins torch's arithmetic, which must happen before torch
    loads): its curve lines as the committed curves.csv writes them."""
    from studies.summary import curves_table, load_all_tests

    done: dict[str, list[str]] = {}

    def run(part: str) -> list[str]:
        if part not in done:
            committed = StudyConfig.from_json((RESULTS / part / "config.json").read_text())
            config = committed.replace(agents=("ppo_scale",), seeds=(0,), scenarios=committed.scenarios[:1],
                                       timesteps=committed.block_steps, final_test_episodes=0)
            folder = run_study(config, tmp_path_factory.mktemp(part), backend="local", workers=1, quiet=True)
            done[part] = curves_table(load_all_tests(folder)).to_csv(index=False, float_format="%.6g").splitlines()
        return done[part]
    return run


def _committed_step_lines(part: str, block: str) -> tuple[list[str], list[str]]:
    """``part``'s curves.csv header, and its ppo_scale lines of run seed 0, first scenario, ``block``."""
    lines = (RESULTS / part / "curves.csv").read_text().splitlines()
    header, scenario = lines[0].split(","), _first_scenario(part)
    col = {name: header.index(name) for name in ("agent", "scenario", "run_seed", "block", "bank")}
    mine = [line for line in lines[1:] if (lambda f: f[col["agent"]] in ("ppo_scale", "ppo_scale_sampled")
            and f[col["scenario"]] == scenario and f[col["run_seed"]] == "0" and f[col["block"]] == block
            and f[col["bank"]] == "block")(line.split(","))]
    return header, mine


@pytest.mark.parametrize("part", SCALE_PARTS)
def test_a_committed_ppo_scale_job_regenerates_on_the_recorded_cpu(ppo_scale_block_1, part):
    """On a CPU of the model and flags the part's meta.json records: block 1's curve points of
    the greedy and the sampled policy, byte for byte."""
    _skip_unless_recorded_cpu(part)
    ours = ppo_scale_block_1(part)
    header, mine = _committed_step_lines(part, "1")
    bank, block = header.index("bank"), ours[0].split(",").index("block")  # the re-run has no bank
    assert ours[0].split(",") == [name for name in header if name != "bank"]
    assert len(mine) == 2 and [",".join(f for i, f in enumerate(line.split(",")) if i != bank)
                               for line in mine] == [line for line in ours[1:] if line.split(",")[block] == "1"]


@pytest.mark.parametrize("part", SCALE_PARTS)
def test_a_committed_ppo_scale_job_lands_in_the_committed_spread_on_any_cpu(ppo_scale_block_1, part):
    """Elsewhere torch (or NumPy's last bit) may train another policy: its sampled policy's expected
    return after block 1 lies in the 99% prediction interval of the 5 committed runs', which
    excludes report-at-once's -1000 (1 - 1 / cells) (a learner that learned nothing fails)."""
    import numpy as np

    header = ppo_scale_block_1(part)[0].split(",")
    rows = [dict(zip(header, line.split(","), strict=True)) for line in ppo_scale_block_1(part)[1:]]
    (ours,) = [r for r in rows if r["agent"] == "ppo_scale_sampled" and r["block"] == "1"]
    runs = np.array([float(r["mean_expected_return"])
                     for r in _committed_block(part, "ppo_scale_sampled", "1").values()])
    assert runs.size == 5
    half = _prediction_half_width(runs)
    ((rows, cols),) = StudyConfig.from_json((RESULTS / part / "config.json").read_text()).grids
    assert abs(-1000 * (1 - 1 / (rows * cols)) - runs.mean()) > half, (runs.mean(), half)
    assert abs(float(ours["mean_expected_return"]) - runs.mean()) <= half, (ours["mean_expected_return"], half)
