"""`baselines.imitation`: behaviour cloning of a reference policy onto a learner's observation."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.imitation import (
    DEMONSTRATION_BANK_START,
    check_teacher,
    clone_row,
    demonstrations,
    fit,
    main,
    teacher_policy,
)
from baselines.reference_stats import make_policy
from leak_env.actions import REPORT
from leak_env.env import LeakDetectionEnv

KW = {"rows": 3, "cols": 3, "scenario": "corr_corr", "max_steps": 1000}


def _lockstep(seeds, representation, actor=None, cap=None):
    """Per seed, single envs in lockstep (the readings do not depend on the observation asked
    for): the learner's observations and seek's actions (its labels) of the episode, played by
    seek or by ``actor`` (a function of the learner's observation), for at most ``cap`` steps."""
    seek = make_policy("seek", 3, 3)
    episodes = []
    for seed in seeds:
        teacher_env = LeakDetectionEnv(**KW, representation="belief_state")
        learner_env = LeakDetectionEnv(**KW, representation=representation)
        (view, _), (seen, _) = teacher_env.reset(seed=seed), learner_env.reset(seed=seed)
        pairs, done = [], False
        while not done and (cap is None or len(pairs) < cap):
            label = int(seek.predict(view)[0])
            pairs.append((seen.astype(np.float32).tobytes(), label))
            action = label if actor is None else actor(seen)
            view, _, done, _, _ = teacher_env.step(action)
            seen, _, _, _, _ = learner_env.step(action)
        episodes.append(pairs)
    return episodes


def _batched_order(episodes, batch):
    """The order in which a batch of side-by-side episodes records its steps: batch by batch,
    step 0 of every episode of the batch, then step 1 of those still running, and so on."""
    order = []
    for lo in range(0, len(episodes), batch):
        group = episodes[lo : lo + batch]
        for t in range(max(map(len, group))):
            order += [(lo + i, e[t]) for i, e in enumerate(group) if t < len(e)]
    return order


@pytest.mark.parametrize("short", [0, 3], ids=["whole", "cut"])
def test_demonstrations_are_the_teachers_own_episodes_seen_through_the_learners_eyes(short):
    """Independent path: single envs in lockstep on the same seeds, one observed as the teacher's
    ``belief_state``, one as the learner's ``ego_0+t``. The batched recorder must give the same
    pairs in the order a batch plays them, cut where the count is reached, and count the episodes
    the kept steps came from."""
    seek = make_policy("seek", 3, 3)
    episodes = _lockstep(range(DEMONSTRATION_BANK_START, DEMONSTRATION_BANK_START + 8), "ego_0+t")
    order = _batched_order(episodes, 4)  # two batches of 4 episodes
    steps = len(order) - short
    obs, actions, count = demonstrations(seek, KW, "ego_0+t", steps, DEMONSTRATION_BANK_START, batch=4)
    assert list(zip(map(bytes, obs), actions.tolist(), strict=True)) == [pair for _, pair in order[:steps]]
    assert len(set(actions.tolist())) > 2
    assert count == len({e for e, _ in order[:steps]})


def test_in_dagger_rounds_the_actor_plays_and_the_teacher_labels():
    """An actor that always senses keeps every episode going; the recorded actions must be seek's
    labels in the states the actor reaches (single envs in lockstep, as above), not its own."""
    from leak_env.actions import SENSE

    class AlwaysSense:
        def predict(self, observation, state=None, episode_start=None, deterministic=True):
            return np.full(len(observation), SENSE, np.int64), state

    seek = make_policy("seek", 3, 3)
    seeds = range(DEMONSTRATION_BANK_START, DEMONSTRATION_BANK_START + 3)
    episodes = _lockstep(seeds, "ego_0", actor=lambda seen: SENSE, cap=10)
    obs, actions, count = demonstrations(seek, KW, "ego_0", 30, DEMONSTRATION_BANK_START, batch=3,
                                         actor=AlwaysSense())
    assert list(zip(map(bytes, obs), actions.tolist(), strict=True)) == [p for _, p in _batched_order(episodes, 3)]
    assert count == 3 and set(actions.tolist()) != {SENSE}  # seek would have flown: labels, not the actor's play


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
    """On 3x3, seek-and-sense's play seen through ``ego_0+t`` is largely learnable: from 40,000
    steps (20,000 of the teacher's, then a DAgger round of 20,000) the clone fits most of its actions,
    reports the leak's cell far more often than a uniform guess (1 in 9; a clone that never
    reports: 0) and scores far above report-at-once's expected -889 (a clone that senses to the
    abort scores -3000)."""
    row = clone_row(3, 3, "ego_0+t", steps=40_000, episodes=200, epochs=5, rounds=1)
    assert row["train_accuracy"] > 0.6
    assert row["clone_correct_rate"] > 0.25 and row["clone_return"] > -800


def test_fit_is_deterministic_and_leaves_the_global_random_states_alone():
    """Two fits after different global torch seeds give the same clone (it draws from its own
    generator only), and neither fit moves numpy's or torch's global state."""
    import torch

    rng = np.random.default_rng(1)
    x = rng.random((300, 5)).astype(np.float32)
    y = (x[:, 0] > 0.5).astype(np.int64) * REPORT
    clones = []
    for global_seed in (0, 1):
        torch.manual_seed(global_seed)
        np_state, torch_state = np.random.get_state()[1].copy(), torch.get_rng_state().clone()
        clones.append(fit(x, y, seed=3, epochs=2))
        assert (np.random.get_state()[1] == np_state).all() and torch.equal(torch.get_rng_state(), torch_state)
    (one, acc_one), (two, acc_two) = clones
    assert acc_one == acc_two
    for a, b in zip(one.net.state_dict().values(), two.net.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    assert one.predict(x[0])[0] in range(REPORT + 1)  # one observation -> one action


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"seed": -1}, "seed must be an integer >= 0"),
    ({"epochs": True}, "epochs must be an integer >= 1"),
    ({"batch_size": 0}, "batch_size must be an integer >= 1"),
    ({"hidden": (64, 0)}, "each width of hidden must be an integer >= 1"),
    ({"learning_rate": 0.0}, "learning_rate must be a number > 0"),
    ({"actions": np.full(10, 6)}, "actions must be 10 integers in 0..5"),
    ({"observations": np.zeros((0, 3))}, r"observations must be a \(n, features\) array with n >= 1"),
])
def test_bad_fit_arguments_are_named(kwargs, message):
    args = {"observations": np.zeros((10, 3), np.float32), "actions": np.zeros(10, np.int64), "seed": 0, **kwargs}
    with pytest.raises(ValueError, match=message):
        fit(**args)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"steps": 0}, "steps must be an integer >= 1"),
    ({"first_seed": -1}, "first_seed must be an integer >= 0"),
    ({"batch": 0}, "batch must be an integer >= 1"),
])
def test_bad_demonstration_arguments_are_named(kwargs, message):
    args = {"steps": 10, "first_seed": 0, **kwargs}
    with pytest.raises(ValueError, match=message):
        demonstrations(make_policy("seek", 3, 3), KW, "ego_0", **args)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"steps": 0}, "steps must be an integer >= 1"),
    ({"epochs": 0}, "epochs must be an integer >= 1"),
    ({"teacher": "random"}, "teacher 'random' is not a deterministic reference policy"),
    ({"episodes": 1}, "episodes must be an integer >= 2"),
    ({"run_seed": -1}, r"run_seed must be an integer in 0\.\.9999"),
    ({"rounds": -1}, r"rounds must be an integer in 0\.\.99"),
    ({"rounds": 100}, r"rounds must be an integer in 0\.\.99"),
    ({"steps": 2.5}, "steps must be an integer >= 1"),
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


@pytest.mark.parametrize("gamma", [1.0, 0.5])
def test_rollouts_record_whole_episodes_with_the_time_feature_and_the_return_from_each_step(gamma):
    """Independent path: seek in single envs cut at 12 steps (some episodes abort there), one
    observed as ``belief_state``, one as ``ego_0``. With ``whole_episodes`` the batched recorder
    plays every episode of its last batch to the end (here: one step asked, one batch of 4
    episodes recorded), appends ``max(0, 1 - t / 8)`` for the t-th action of an episode (0 from
    t = 8 on), and gives each step the sum of its episode's rewards from that step on, the j-th
    later one weighted by gamma ** j."""
    from baselines.imitation import rollouts

    kw = {**KW, "max_steps": 12}
    seek = make_policy("seek", 3, 3)
    episodes = []
    for seed in range(DEMONSTRATION_BANK_START, DEMONSTRATION_BANK_START + 4):
        teacher_env = LeakDetectionEnv(**kw, representation="belief_state")
        learner_env = LeakDetectionEnv(**kw, representation="ego_0")
        (view, _), (seen, _) = teacher_env.reset(seed=seed), learner_env.reset(seed=seed)
        steps, done = [], False
        while not done:
            label = int(seek.predict(view)[0])
            feature = np.float32(max(0.0, 1.0 - len(steps) / 8))
            steps.append([np.append(seen.astype(np.float32), feature).tobytes(), label])
            view, reward, done, truncated, _ = teacher_env.step(label)
            seen = learner_env.step(label)[0]
            steps[-1].append(reward)
            assert not truncated  # an abort terminates (SPEC.md section 2)
        episodes.append([(obs, label, sum(gamma ** j * r for j, (*_, r) in enumerate(steps[k:])))
                         for k, (obs, label, _) in enumerate(steps)])
    assert any(len(e) == 12 for e in episodes) and any(len(e) < 12 for e in episodes)
    recorded = rollouts(seek, kw, "ego_0", 1, DEMONSTRATION_BANK_START, batch=4, time_horizon=8, whole_episodes=True,
                        gamma=gamma)
    got = list(zip(map(bytes, recorded.observations), recorded.actions.tolist(), strict=True))
    expected = [pair for _, pair in _batched_order(episodes, 4)]
    assert got == [(obs, label) for obs, label, _ in expected]
    assert recorded.returns == pytest.approx([ret for *_, ret in expected], rel=1e-12)
    assert recorded.episodes == 4


def _tiny_ppo(n_envs=4, **warm):
    from baselines.sb3_agents import make_learning_env, make_model, single_thread
    from baselines.sb3_configs import PPOConfig

    single_thread()  # as train_and_evaluate does: torch's initial weights depend on its thread count
    config = PPOConfig(n_envs=n_envs, n_steps=16, batch_size=32, n_epochs=1, train_max_steps=20, **warm)
    env_kwargs = {**KW, "representation": "ego_0+argmax"}
    return config, env_kwargs, make_model(config, make_learning_env(config, env_kwargs), seed=0)


def test_a_warm_start_copies_seek_into_ppo_and_values_its_play():
    """After 6,000 env steps of seek's own play (no DAgger round: every value target is seek's
    return), PPO's greedy policy picks seek's action in most states seek reaches on other
    episodes (a random net: about 1 in 6) and its value net gives their start states a value near
    seek's mean scaled return on 20-step episodes (their returns times 1/1000; a random critic
    outputs about 0)."""
    import torch

    from baselines.imitation import rollouts, warm_start

    config, env_kwargs, model = _tiny_ppo()
    learning = {**env_kwargs, "max_steps": 20}
    warm = warm_start(model, "seek", learning, 6_000, run_seed=0, rounds=0, epochs=5, time_horizon=20,
                      reward_scale=1e-3)
    assert warm["warm_start_steps"] >= 6_000 and warm["warm_start_accuracy"] > 0.8
    seek = make_policy("seek", 3, 3)
    fresh = rollouts(seek, {**KW, "max_steps": 20}, "ego_0+argmax", 2_000, 5_000_000, time_horizon=20,
                     whole_episodes=True)
    agree = (model.predict(fresh.observations, deterministic=True)[0] == fresh.actions).mean()
    assert agree > 0.8
    starts = fresh.observations[:512]  # the first recorded step of each episode of the first batch (512)
    with torch.no_grad():
        values = model.policy.predict_values(torch.from_numpy(starts)).numpy().ravel()
    expected = fresh.returns[:512].mean() * 1e-3
    assert abs(values.mean() - expected) < 0.15 * abs(expected)


def test_a_warm_start_is_deterministic_and_leaves_the_global_random_states_alone():
    """Two warm starts of the same fresh model with the same run seed give the same weights (the
    run seed's demonstrations, a minibatch order from its own generator); another run seed gives
    other weights; numpy's and torch's global states are as they were before each warm start."""
    import torch

    from baselines.imitation import warm_start

    nets = []
    for run_seed in (1, 1, 2):
        _, env_kwargs, model = _tiny_ppo()
        torch.manual_seed(run_seed * 7)  # a global state that differs between the runs
        np_state, torch_state = np.random.get_state()[1].copy(), torch.get_rng_state().clone()
        warm_start(model, "seek", {**env_kwargs, "max_steps": 20}, 1_000, run_seed=run_seed, rounds=1, epochs=1,
                   time_horizon=20, reward_scale=1e-3)
        assert (np.random.get_state()[1] == np_state).all() and torch.equal(torch.get_rng_state(), torch_state)
        nets.append(model.policy.state_dict())
    for a, b in zip(nets[0].values(), nets[1].values(), strict=True):
        assert torch.equal(a, b)
    assert any(not torch.equal(a, b) for a, b in zip(nets[0].values(), nets[2].values(), strict=True))


def test_a_warm_start_refuses_an_observation_the_model_does_not_read():
    from baselines.imitation import warm_start

    _, env_kwargs, model = _tiny_ppo()
    with pytest.raises(ValueError, match=r"the model observes \(24,\) features; .*'ego_0\+argmax' gives \(23,\)"):
        warm_start(model, "seek", {**env_kwargs, "max_steps": 20}, 100, run_seed=0, rounds=0, time_horizon=None)


@pytest.mark.parametrize(("warm", "message"), [
    ({"warm_start_teacher": "seek"}, "warm_start_teacher and warm_start_steps go together"),
    ({"warm_start_steps": 100}, "warm_start_teacher and warm_start_steps go together"),
    ({"warm_start_teacher": "random", "warm_start_steps": 100}, "warm_start_teacher 'random' is not a deterministic"),
    ({"warm_start_teacher": "seek", "warm_start_steps": -1}, "warm_start_steps must be an integer >= 0"),
    ({"warm_start_teacher": "seek", "warm_start_steps": 10, "warm_start_epochs": 0},
     "warm_start_epochs must be an integer >= 1"),
    ({"warm_start_teacher": "seek", "warm_start_steps": 10, "warm_start_rounds": 1.5},
     "warm_start_rounds must be an integer >= 0"),
    ({"warm_start_teacher": "seek", "warm_start_steps": 3, "warm_start_rounds": 3},
     r"warm_start_rounds must be below warm_start_steps \(3\)"),
])
def test_bad_warm_start_options_are_named(warm, message):
    from baselines.sb3_configs import PPOConfig

    with pytest.raises(ValueError, match=message):
        PPOConfig(**warm)


def test_a_tuned_teacher_plays_with_the_parameters_tuned_for_the_learners_setting():
    # SPEC.md's reading-B rule on 3x3 corr_corr (threshold 0.97, 24 senses) is the tuned file's choice.
    kwargs = {"rows": 3, "cols": 3, "scenario": "corr_corr", "max_steps": 1000, "representation": "ego_0"}
    tuned = teacher_policy("seek_tuned", {**kwargs, "latents": "step"})
    assert (tuned.config.threshold, tuned.config.patience) == (0.97, 24)
    untuned = teacher_policy("seek", {**kwargs, "latents": "step"})
    assert (untuned.config.threshold, untuned.config.patience) == (0.6, 6)  # SeekConfig's defaults
    # Another reading reads another file.
    assert teacher_policy("seek_tuned", kwargs).config != tuned.config
    check_teacher("seek_tuned")
    with pytest.raises(ValueError, match="teacher 'random_tuned' is not a deterministic reference policy"):
        check_teacher("random_tuned")
