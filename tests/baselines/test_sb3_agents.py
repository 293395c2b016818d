"""SB3 baselines: every learner trains and reproduces its rows; env paths agree; configs round-trip."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from baselines.sb3_agents import (  # noqa: E402
    DoubleDQN,
    EpisodeAdapter,
    make_learning_env,
    make_model,
    time_feature,
    train_and_evaluate,
)
from baselines.sb3_configs import (  # noqa: E402
    CONFIGS,
    DQNConfig,
    PPOConfig,
    QRDQNConfig,
    RecurrentPPOConfig,
    config_from_dict,
    load_config,
)
from leak_env import LeakDetectionEnv  # noqa: E402
from leak_env.evaluation import REPORT, SENSE, evaluate  # noqa: E402

ENV = dict(rows=3, cols=3, scenario="corr_corr", representation="ego_0", max_steps=40)
SEEDS = [1_000_000 + j for j in range(6)]
TINY = {
    "dqn": DQNConfig(learning_starts=50, buffer_size=1_000, batch_size=16, target_update_interval=50,
                     train_max_steps=30, net_arch=(16,)),
    "qrdqn": QRDQNConfig(learning_starts=50, buffer_size=1_000, batch_size=16, target_update_interval=50,
                         train_max_steps=30, net_arch=(16,), n_quantiles=5),
    "ppo": PPOConfig(n_envs=4, n_steps=32, batch_size=64, n_epochs=2, train_max_steps=30, net_arch=(16,)),
    "recurrent_ppo": RecurrentPPOConfig(n_envs=4, n_steps=32, batch_size=64, n_epochs=2, train_max_steps=30,
                                        net_arch=(16,), lstm_hidden_size=8),
}


def _run(config, seed, **kwargs):
    rows = list(train_and_evaluate(config, ENV, SEEDS, seed, total_timesteps=300, eval_every_episodes=15, **kwargs))
    return [{k: v for k, v in r.items() if not k.endswith("wall_s")} for r in rows]


@pytest.mark.parametrize("algo", sorted(TINY))
def test_learner_trains_and_reproduces_its_rows(algo):
    config = TINY[algo]
    rows = _run(config, seed=3)
    again = _run(config, seed=3)
    assert rows == again
    tests = [r for r in rows if r["kind"] == "test"]
    learning = [r for r in rows if r["kind"] == "learning"]
    assert len(learning) >= 2 and tests
    assert {r["deterministic"] for r in tests} == ({True, False} if "ppo" in algo else {True})
    assert all(r["agent"] == algo and r["rows"] == 3 and r["gamma"] == 1.0 for r in rows)
    assert [r["block"] for r in learning] == list(range(1, len(learning) + 1))
    assert all(np.diff([r["learning_steps"] for r in learning]) > 0)
    assert sum(r["episodes"] for r in learning) == learning[-1]["learning_episodes"]
    per_block = len(SEEDS) * (2 if "ppo" in algo else 1)
    assert len(tests) == per_block * len(learning)
    assert all(r["length"] <= ENV["max_steps"] for r in tests)
    # the run seed matters: another seed learns from other episodes
    other = [r for r in _run(config, seed=4) if r["kind"] == "learning"]
    assert [r["mean_return"] for r in other] != [r["mean_return"] for r in learning]


@pytest.mark.parametrize("algo", ["dqn", "recurrent_ppo"])
def test_trace_seed_adds_a_replayable_episode_of_the_trained_model(algo):
    from leak_env import LeakDetectionEnv

    rows = _run(TINY[algo], seed=3, trace_seed=SEEDS[0])
    assert [r["kind"] for r in rows].count("episode") == 1 and rows[-1]["kind"] == "episode"
    trace = rows[-1]
    assert trace["episode_seed"] == SEEDS[0] and trace["learning_steps"] == rows[-2]["learning_steps"]
    actions = [int(a) for a in trace["actions"].split()]
    env = LeakDetectionEnv(**ENV)
    env.reset(seed=SEEDS[0])
    total, terminated = 0.0, False
    for action in actions:
        _, reward, terminated, _, info = env.step(action)
        total += reward
    assert terminated and len(actions) == trace["length"] and total == trace["return"]
    assert info["outcome"] == trace["outcome"]
    assert [r for r in rows if r["kind"] != "episode"] == _run(TINY[algo], seed=3)  # nothing else changes


def test_rows_keep_scale_and_test_budget_apart():
    # learning rewards are scaled, test returns are not: an abort at the test budget is -2000 - max_steps
    config = replace(TINY["dqn"], exploration_initial_eps=0.0, exploration_final_eps=0.0)
    rows = _run(config, seed=5, eval_at_start=True)
    first = [r for r in rows if r["kind"] == "test" and r["block"] == 0]
    assert len(first) == len(SEEDS)
    for r in first:
        assert r["return"] == -2000 - ENV["max_steps"] if r["outcome"] == "abort" else r["return"] <= 0
    learning = [r for r in rows if r["kind"] == "learning"]
    assert all(r["mean_return"] < -1 for r in learning)  # unscaled: any step costs -1


def test_seed_clash_with_the_test_bank_is_refused():
    with pytest.raises(ValueError, match="test bank"):
        next(train_and_evaluate(TINY["ppo"], ENV, SEEDS, SEEDS[2] - 1, 100, 10))


@pytest.mark.parametrize("time_feat", [False, True])
def test_batched_learning_env_matches_dummy_vec_env(time_feat):
    config = replace(TINY["ppo"], time_feature=time_feat, reward_scale=0.01)
    ours, ref = make_learning_env(config, ENV, "batched"), make_learning_env(config, ENV, "dummy")
    ours.seed(7)
    ref.seed(7)
    obs, obs_r = ours.reset(), ref.reset()
    finished = 0
    t = np.zeros(config.n_envs, np.int64)  # actions of each env's episode (the lean info has no "t")
    for _ in range(300):
        np.testing.assert_array_equal(obs, obs_r)
        actions = np.where(obs[:, 9] < 0.8, REPORT, SENSE)  # a fixed policy of the observation
        obs, rew, done, info = ours.step(actions)
        obs_r, rew_r, done_r, info_r = ref.step(actions)
        t += 1
        np.testing.assert_array_equal(rew, rew_r)
        np.testing.assert_array_equal(done, done_r)
        if time_feat:  # the feature restarts with every episode; the terminal one is the episode's last
            np.testing.assert_allclose(obs[:, -1], np.where(done, 1.0, np.maximum(0, 1 - t / 30)), rtol=1e-6)
        for i in np.flatnonzero(done):
            finished += 1
            assert info[i]["outcome"] == info_r[i]["outcome"] and info[i]["episode"]["l"] == t[i]
            if time_feat:
                assert info[i]["terminal_observation"][-1] == pytest.approx(max(0.0, 1 - t[i] / 30))
            np.testing.assert_array_equal(info[i]["terminal_observation"], info_r[i]["terminal_observation"])
            assert info[i]["episode"]["r"] == info_r[i]["episode"]["r"]
        t[done] = 0
    assert finished > 20
    assert obs.shape[1] == 18 + time_feat


@pytest.mark.parametrize("algo", ["dqn", "ppo"])
def test_step_blocks_test_every_seed_at_exact_multiples_of_block_steps(algo):
    """Episode blocks tested wherever an episode ended (7,011 to 22,575 steps for 15,000)."""
    config = TINY[algo]  # PPO: 4 envs, rollouts of 128 steps, so 360 is not a rollout's end
    for seed in (3, 8):
        rows = list(train_and_evaluate(config, ENV, SEEDS[:2], seed, total_timesteps=360, block_steps=96,
                                       eval_at_start=True))
        marks = [0, 96, 192, 288, 360]
        assert [r["learning_steps"] for r in rows if r["kind"] == "learning"] == marks[1:]
        assert sorted({r["learning_steps"] for r in rows if r["kind"] == "test"}) == marks
        assert [r["block"] for r in rows if r["kind"] == "learning"] == [1, 2, 3, 4]


def test_step_blocks_must_land_on_exact_steps():
    with pytest.raises(ValueError, match=r"block_steps must be a multiple of n_envs \(4\)"):
        next(train_and_evaluate(TINY["ppo"], ENV, SEEDS, 3, 400, block_steps=90))
    with pytest.raises(ValueError, match=r"total_timesteps must be a multiple of n_envs \(4\)"):
        next(train_and_evaluate(TINY["ppo"], ENV, SEEDS, 3, 402, block_steps=100))
    with pytest.raises(ValueError, match="one of eval_every_episodes and block_steps"):
        next(train_and_evaluate(TINY["ppo"], ENV, SEEDS, 3, 400, 10, block_steps=100))
    with pytest.raises(ValueError, match="one of eval_every_episodes and block_steps"):
        next(train_and_evaluate(TINY["ppo"], ENV, SEEDS, 3, 400))


@pytest.mark.parametrize("algo", ["dqn", "ppo"])
def test_learner_learns_the_same_on_both_env_paths(algo):
    rows = [_run(TINY[algo], seed=2, vec_env=v) for v in ("batched", "dummy")]
    assert rows[0] == rows[1]


def test_time_feature_matches_sb3_contrib_formula():
    obs = np.zeros((3, 2), np.float32)
    out = time_feature(obs, np.array([0, 50, 300]), 200)
    np.testing.assert_allclose(out[:, -1], [1.0, 0.75, 0.0])


class _CountingPolicy:
    """A recurrent stand-in: its state counts steps; it reports after a delay read off the first obs."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        n = len(observation)
        count = np.zeros((1, n, 1)) if state is None else state[0].copy()
        delay = np.zeros((1, n, 1)) if state is None else state[1].copy()
        count[:, episode_start] = 0
        corner = observation[episode_start, :9].argmax(axis=1)  # the start corner's partition
        delay[0, episode_start, 0] = 2 + (2 * corner) % 7  # 2, 6, 7 or 4 steps
        actions = np.where(count[0, :, 0] >= delay[0, :, 0], REPORT, SENSE)
        return actions, (count + 1, delay)


def test_episode_adapter_carries_recurrent_state_like_single_episodes():
    kw = {**ENV, "max_steps": 6}  # some episodes abort before their delay
    policy = _CountingPolicy()
    seeds = [1_000_000 + j for j in range(16)]
    rows = evaluate(EpisodeAdapter(policy, kw["max_steps"]), kw, seeds)
    for row, seed in zip(rows, seeds, strict=True):
        env = LeakDetectionEnv(**kw)
        obs, _ = env.reset(seed=seed)
        state, start, ret, done, length = None, np.ones(1, np.bool_), 0.0, False, 0
        while not done:
            action, state = policy.predict(obs[None], state, start)
            obs, reward, done, _, info = env.step(int(action[0]))
            start[:] = False
            ret, length = ret + reward, length + 1
        assert (row["return"], row["length"], row["outcome"]) == (ret, length, info["outcome"])
    adapter = EpisodeAdapter(policy, kw["max_steps"])
    assert evaluate(adapter, kw, seeds) == rows and evaluate(adapter, kw, seeds) == rows  # reusable
    lengths = {r["length"] for r in rows}
    assert lengths == {3, 5, 6}  # reports after 2 and 4 senses, aborts at max_steps


@pytest.mark.parametrize("algo", ["dqn", "ppo"])
def test_learning_without_log_dir_writes_no_folder(tmp_path, monkeypatch, algo):
    """SB3's default logger makes an empty ``SB3-<date>`` folder in the temp dir per ``learn``; ours none."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    config = TINY[algo]
    make_model(config, make_learning_env(config, ENV), seed=0).learn(64)
    assert not list(tmp_path.glob("SB3-*"))


def test_double_q_selects_the_subclass():
    env = make_learning_env(TINY["dqn"], ENV)
    assert type(make_model(TINY["dqn"], env, seed=0)) is DoubleDQN
    assert type(make_model(replace(TINY["dqn"], double_q=False), env, seed=0)).__name__ == "DQN"


@pytest.mark.parametrize("algo", sorted(CONFIGS))
def test_config_round_trip_through_json(algo):
    config = replace(TINY[algo], net_arch=(32, 8))
    again = config_from_dict(json.loads(json.dumps(config.to_dict())))
    assert again == config and type(again) is type(config)
    assert config.to_dict()["algo"] == algo
    assert "net_arch" not in config.sb3_kwargs() and "reward_scale" not in config.sb3_kwargs()
    assert config.policy_kwargs()["net_arch"] == [32, 8]
    with pytest.raises(ValueError, match="no field"):
        type(config).from_dict({**config.to_dict(), "learning_rat": 1e-3})
    with pytest.raises(ValueError, match="is for algo"):
        type(config).from_dict({**config.to_dict(), "algo": "other"})


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="reward_scale"):
        PPOConfig(reward_scale=0.0)
    with pytest.raises(ValueError, match="train_max_steps"):
        DQNConfig(train_max_steps=0)
    with pytest.raises(ValueError, match="algo"):
        config_from_dict({"algo": "a2c"})


def test_committed_configs_load():
    paths = sorted((Path(__file__).parents[2] / "baselines" / "configs").glob("*.json"))
    assert paths
    for path in paths:
        assert load_config(path).algo in CONFIGS


def test_log_dir_gets_sb3_csv_and_tensorboard_logs(tmp_path):
    pytest.importorskip("tensorboard")
    rows = _run(TINY["ppo"], seed=1, log_dir=tmp_path)
    assert rows
    assert (tmp_path / "progress.csv").read_text().count("\n") >= 2
    assert list(tmp_path.glob("events.out.tfevents.*"))


@pytest.mark.parametrize("algo", sorted(CONFIGS))
def test_tuner_space_holds_the_defaults(algo):
    optuna = pytest.importorskip("optuna")
    from baselines.tune import base_params, sample_config

    base = CONFIGS[algo]()
    assert sample_config(optuna.trial.FixedTrial(base_params(base)), base) == base


def test_testing_does_not_change_the_learning_run():
    # sampled test actions draw from a forked torch generator, so learning is the same without them
    with_sampling = [r for r in _run(TINY["ppo"], seed=6) if r["kind"] == "learning"]
    without = [r for r in _run(TINY["ppo"], seed=6, stochastic_eval=False) if r["kind"] == "learning"]
    assert with_sampling == without


def test_double_q_target_uses_the_online_argmax():
    torch = pytest.importorskip("torch")
    config = replace(TINY["dqn"], n_steps=1, learning_rate=0.0)
    model = make_model(config, make_learning_env(config, ENV), seed=0)  # with a logger that writes nowhere
    with torch.no_grad():
        for p in model.q_net_target.parameters():
            p.mul_(-3.0)  # target net != online net, so their argmaxes differ
    rng = np.random.default_rng(0)
    obs, nxt = rng.random((2, 1, 19)).astype(np.float32)
    model.replay_buffer.add(obs, nxt, np.array([2]), np.array([-0.5]), np.array([False]), [{}])
    model.train(gradient_steps=1, batch_size=4)
    with torch.no_grad():
        online, target = model.q_net(torch.as_tensor(nxt))[0], model.q_net_target(torch.as_tensor(nxt))[0]
        current = model.q_net(torch.as_tensor(obs))[0, 2]
    assert online.argmax() != target.argmax()
    expected = torch.nn.functional.smooth_l1_loss(current, -0.5 + target[online.argmax()])
    vanilla = torch.nn.functional.smooth_l1_loss(current, -0.5 + target.max())
    assert model.logger.name_to_value["train/loss"] == pytest.approx(float(expected), rel=1e-5)
    assert float(expected) != pytest.approx(float(vanilla), rel=1e-3)


def test_the_learning_env_reads_the_evidence_feature_on_the_test_scale():
    """SB3 learns on episodes cut at train_max_steps (30) but tests on max_steps (40 here): the
    '+t' feature of its learning observations is the test env's, log2(1 + t) / log2(41)."""
    config = replace(TINY["ppo"], time_feature=False, n_envs=1)
    venv = make_learning_env(config, {**ENV, "representation": "ego_0+t"})
    venv.seed(3)
    venv.reset()
    for _ in range(3):
        obs, *_ = venv.step(np.array([4]))  # sense: the episode runs on
    assert obs[0, -1] == np.float32(2 / np.log2(41))
