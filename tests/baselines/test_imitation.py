"""`baselines.imitation`: behaviour cloning of a reference policy onto a learner's observation."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.imitation import DEMONSTRATION_BANK_START, clone_row, demonstrations, fit, main
from baselines.reference_stats import make_policy
from leak_env.actions import REPORT
from leak_env.env import LeakDetectionEnv

KW = {"rows": 3, "cols": 3, "scenario": "corr_corr", "max_steps": 1000}


def test_demonstrations_are_the_teachers_own_episodes_seen_through_the_learners_eyes():
    """Independent path: two single envs in lockstep on the same seeds (the readings do not depend
    on the observation asked for), one observed as the teacher's ``belief_state``, one as the
    learner's ``ego_0+t``; the batched recorder must give the same pairs and count the episodes."""
    seek = make_policy("seek", 3, 3)
    mine_obs, mine_actions = [], []
    for seed in range(DEMONSTRATION_BANK_START, DEMONSTRATION_BANK_START + 8):  # two batches of 4 episodes
        teacher_env = LeakDetectionEnv(**KW, representation="belief_state")
        learner_env = LeakDetectionEnv(**KW, representation="ego_0+t")
        (view, _), (seen, _) = teacher_env.reset(seed=seed), learner_env.reset(seed=seed)
        done = False
        while not done:
            action = int(seek.predict(view)[0])
            mine_obs.append(seen)
            mine_actions.append(action)
            view, _, done, _, _ = teacher_env.step(action)
            seen, _, _, _, _ = learner_env.step(action)
    obs, actions, episodes = demonstrations(seek, KW, "ego_0+t", len(mine_actions), DEMONSTRATION_BANK_START, batch=4)
    # The batch records its episodes step by step side by side: compare the (observation, action) pairs as sets.
    ours = sorted(zip(map(bytes, obs), actions.tolist(), strict=True))
    theirs = sorted(zip((o.astype(np.float32).tobytes() for o in mine_obs), mine_actions, strict=True))
    assert len(set(mine_actions)) > 2 and ours == theirs
    assert episodes == 8


def test_a_clone_of_report_at_once_plays_it_exactly():
    """Report-at-once's episodes last one step, so 500 steps are 500 episodes of one action (also
    in the DAgger rounds, where the clone plays); a constant action is a function of any
    observation, so the clone copies it without error and plays the teacher's episodes: a paired
    difference of 0."""
    row = clone_row(3, 3, "ego_0", teacher="report_at_once", steps=500, episodes=100, epochs=3)
    assert row["demo_episodes"] == 500 and row["train_accuracy"] == 1.0
    assert row["clone_return"] == row["teacher_return"] and row["diff_mean"] == 0.0
    assert row["clone_length"] == 1.0 and row["clone_abort_rate"] == 0.0


def test_a_clone_of_seek_on_the_evidence_feature_finds_the_leak_far_more_often_than_a_guess():
    """On 3x3, seek-and-sense's play seen through ``ego_0+t`` is largely learnable: from 20,000
    steps (the teacher's, then one DAgger round) the clone fits most of the teacher's actions,
    reports the leak's cell far more often than a uniform guess (1 in 9; a clone that never
    reports: 0) and scores far above report-at-once's expected -889 (a clone that senses to the
    abort scores -3000)."""
    row = clone_row(3, 3, "ego_0+t", steps=40_000, episodes=200, epochs=5, rounds=1)
    assert row["train_accuracy"] > 0.6
    assert row["clone_correct_rate"] > 0.25 and row["clone_return"] > -800
    assert row["diff_ci_low"] <= row["diff_mean"] <= row["diff_ci_high"]


def test_fit_is_deterministic_and_leaves_the_global_random_states_alone():
    import torch

    rng = np.random.default_rng(1)
    x = rng.random((300, 5)).astype(np.float32)
    y = (x[:, 0] > 0.5).astype(np.int64) * REPORT
    np_state, torch_state = np.random.get_state()[1].copy(), torch.get_rng_state().clone()
    (one, acc_one), (two, acc_two) = fit(x, y, seed=3, epochs=2), fit(x, y, seed=3, epochs=2)
    assert acc_one == acc_two
    for a, b in zip(one.net.state_dict().values(), two.net.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    assert (np.random.get_state()[1] == np_state).all() and torch.equal(torch.get_rng_state(), torch_state)
    assert one.predict(x[0])[0] in range(REPORT + 1)  # one observation -> one action


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"steps": 0}, "steps must be an integer >= 1"),
    ({"epochs": 0}, "epochs must be an integer >= 1"),
    ({"teacher": "random"}, "teacher 'random' is not a deterministic reference policy"),
    ({"episodes": 1}, "episodes must be an integer >= 2"),
    ({"run_seed": -1}, "run_seed must be an integer in 0..9999"),
    ({"rounds": -1}, "rounds must be an integer in 0..steps - 1"),
])
def test_bad_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        clone_row(3, 3, "ego_0", **{"steps": 100, "episodes": 10, "epochs": 1, **kwargs})


def test_the_command_writes_its_rows_and_refuses_bad_input(tmp_path, capsys):
    out = tmp_path / "clone.csv"
    assert main(["--teacher", "report_at_once", "--representation", "ego_0", "--steps", "500", "--episodes", "20",
                 "--epochs", "3", "--seeds", "0", "1", "--out", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert len(lines) == 3 and lines[0].startswith("rows,cols,scenario,representation,teacher,run_seed")
    assert "mean over 2 seeds: clone - report_at_once 0.0" in capsys.readouterr().out
    assert main(["--teacher", "wat", "--seeds", "0"]) == 2
    assert "teacher 'wat' is not a deterministic reference policy" in capsys.readouterr().err
