"""The thesis learners and protocol: hand-worked TD steps, tie-breaking, known-answer learning,
parity (batched == sequential, compiled == reference path) and determinism."""

import copy
import gc
import json
import math

import numpy as np
import pytest
from scipy import stats

from leak_env import LeakDetectionEnv, SensorModel, core, make_representation, table_entries_bound
from leak_env.evaluation import ROW_KEYS, bootstrap_ci, evaluate, evaluate_many
from thesis_agents import (
    AgentConfig,
    LinearQ,
    LinearQAgent,
    Protocol,
    TabularQ,
    TabularQAgent,
    epsilon_greedy,
    lane_streams,
    run,
    run_lanes,
)
from thesis_agents import runner as runner_module
from thesis_agents.cli import main, report_at_once
from thesis_agents.features import compute, feature_tables
from thesis_agents.runner import make_values

NOISELESS = SensorModel(ion=(0.99, 0.01), cond=(0.99, 0.01), mems=(0.99, 0.01), latent=(0.99, 0.01))


def strip_wall(rows):
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]


def order(rows):
    return sorted(rows, key=lambda r: (r["block"], r["kind"], r["run_seed"], r.get("test_episode", -1)))


class Constant:
    """A predictor that always takes one action."""

    def __init__(self, action):
        self.action = action
        self.calls = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.calls.append(len(observation))
        return np.full(len(observation), self.action), state


# --- TD updates worked by hand -------------------------------------------------------------

def test_linear_td_update_by_hand():
    values = LinearQ(3, lanes=2, config=AgentConfig(gamma=0.5, alpha=0.1), representation="test")
    w = np.zeros((6, 3))
    w[0] = [0.0, 0.0, 3.0]
    w[1] = [1.0, 2.0, 0.0]
    values.weights[:] = w
    x = np.array([[1.0, 0.5, 0.0], [1.0, 0.5, 0.0]])
    x_next = np.array([[0.0, 1.0, 1.0], [0.0, 1.0, 1.0]])
    # Q(s,1) = 1 + 1 = 2; max_a Q(s',a) = max(3, 2, 0, ...) = 3; target = -1 + 0.5 * 3 = 0.5;
    # delta = -1.5; theta_1 += 0.1 * -1.5 * x = [-0.15, -0.075, 0].
    values.td_update(x, np.array([1, 1]), np.array([-1.0, -1.0]), np.array([False, False]), x_next,
                     np.array([True, False]))
    np.testing.assert_allclose(values.weights[0, 1], [0.85, 1.925, 0.0])
    np.testing.assert_array_equal(np.delete(values.weights[0], 1, axis=0), np.delete(w, 1, axis=0))
    np.testing.assert_array_equal(values.weights[1], w)  # a lane not learning is untouched
    # Terminal step: target = r = -1, delta = -3, theta_1 += 0.1 * -3 * x.
    values.weights[:] = w
    values.td_update(x, np.array([1, 1]), np.array([-1.0, -1.0]), np.array([True, True]), x_next,
                     np.array([True, True]))
    np.testing.assert_allclose(values.weights[:, 1], [[0.7, 1.85, 0.0]] * 2)


def test_tabular_td_update_by_hand():
    values = TabularQ(lanes=1, config=AgentConfig(learner="tabular", gamma=0.9, alpha=0.5),
                      representation="bins_2", nvec=(1, 2, 2, 2))
    s = values.encode(np.array([[0, 0, 1, 0]]))
    s_next = values.encode(np.array([[0, 1, 0, 1]]))
    values.values[s_next[0]] = [4.0, -2.0, 0.0, 1.0, 0.0, -7.0]
    values.values[s[0], 4] = 2.0
    # target = -1 + 0.9 * 4 = 2.6; Q(s, sense) = 2 + 0.5 * (2.6 - 2) = 2.3.
    values.td_update(s, np.array([4]), np.array([-1.0]), np.array([False]), s_next, np.array([True]))
    assert values.values[s[0], 4] == pytest.approx(2.3)
    # A report (terminal, reward 0): Q(s, report) = 0 + 0.5 * (0 - 0) stays 0; Q(s, north) from
    # its 0 moves halfway to -1000.
    values.td_update(s, np.array([0]), np.array([-1000.0]), np.array([True]), s_next, np.array([True]))
    assert values.values[s[0], 0] == pytest.approx(-500.0)
    assert values.size()[0] == 12  # two states x six actions
    assert values.values[0].tolist() == [0.0] * 6  # the row of unseen states is never written


# --- epsilon-greedy and tie-breaking -------------------------------------------------------

def test_ties_are_broken_uniformly():
    q = np.tile([1.0, -2.0, 1.0, 0.5, -1.0, 1.0], (30_000, 1))
    actions = epsilon_greedy(q, np.random.default_rng(1), epsilon=0.0)
    assert set(np.unique(actions)) == {0, 2, 5}
    counts = np.bincount(actions, minlength=6)[[0, 2, 5]]
    assert stats.chisquare(counts).pvalue > 1e-3
    all_tied = epsilon_greedy(np.zeros((60_000, 6)), np.random.default_rng(2), epsilon=0.0)
    assert stats.chisquare(np.bincount(all_tied, minlength=6)).pvalue > 1e-3


def test_exploration_rate_is_epsilon():
    q = np.tile([0.0, 0.0, 5.0, 0.0, 0.0, 0.0], (40_000, 1))
    actions = epsilon_greedy(q, np.random.default_rng(3), epsilon=0.3)
    # A random action is non-greedy with probability 5/6.
    off = int((actions != 2).sum())
    assert stats.binomtest(off, len(actions), 0.3 * 5 / 6).pvalue > 1e-3


# --- the predictor protocol and persistence ------------------------------------------------

def test_linear_agent_predict_and_save_load(tmp_path):
    weights = np.zeros((6, 4))
    weights[3] = [1.0, 0.0, 0.0, 0.0]
    weights[4] = [0.0, 1.0, 0.0, 0.0]
    agent = LinearQAgent(weights, AgentConfig(gamma=1.0), "custom", np.random.default_rng(0))
    obs = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.0, 0.0]], np.float32)
    actions, state = agent.predict(obs)
    assert actions.tolist() == [3, 4] and state is None
    single, _ = agent.predict(obs[1])
    assert np.ndim(single) == 0 and int(single) == 4
    agent.save(tmp_path / "linear.npz")
    loaded = LinearQAgent.load(tmp_path / "linear.npz")
    np.testing.assert_array_equal(loaded.weights, weights)
    assert loaded.config == agent.config and loaded.representation == "custom"
    with pytest.raises(ValueError, match="not a tabular"):
        TabularQAgent.load(tmp_path / "linear.npz")


def test_tabular_agent_predict_and_save_load(tmp_path):
    values = TabularQ(1, AgentConfig(learner="tabular"), "bins_2", (2, 2, 2, 2))
    rows = values.encode(np.array([[0, 1, 1, 0], [1, 1, 0, 0]]).reshape(2, 4)[:1])
    values.values[rows[0]] = [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    agent = values.agent(0, np.random.default_rng(0))
    action, _ = agent.predict(np.array([0, 1, 1, 0]))
    assert int(action) == 5
    agent.save(tmp_path / "table.npz")
    loaded = TabularQAgent.load(tmp_path / "table.npz", np.random.default_rng(0))
    assert {k: v.tolist() for k, v in loaded.entries().items()} == {(0, 1, 1, 0): [0, 0, 0, 0, 0, 1.0]}
    unseen = loaded.q_values(np.array([[1, 1, 1, 1]]))
    assert unseen.tolist() == [[0.0] * 6]


def test_config_round_trips_through_json_and_validates():
    config = AgentConfig(learner="tabular", epsilon=0.1, gamma=1.0, alpha=0.2)
    assert AgentConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    protocol = Protocol(learning_episodes=12, test_every=5, test_episodes=3)
    assert Protocol.from_dict(json.loads(json.dumps(protocol.to_dict()))) == protocol
    assert protocol.blocks == [5, 5, 2]
    with pytest.raises(ValueError, match="learner"):
        AgentConfig(learner="deep")
    with pytest.raises(ValueError, match="gamma"):
        AgentConfig(gamma=1.5)
    with pytest.raises(ValueError, match="no field"):
        AgentConfig.from_dict({"gama": 0.9})


# --- sizes from the thesis -----------------------------------------------------------------

@pytest.mark.parametrize(
    ("rows", "k", "entries"),
    [(2, 2, 384), (2, 3, 1_944), (2, 4, 6_144), (2, 5, 15_000), (2, 10, 240_000),  # Table 5
     (3, 2, 27_648), (3, 3, 1_062_882), (3, 4, 14_155_776), (3, 5, 105_468_750),  # Table 6
     (3, 10, 54_000_000_000)],
)
def test_table_entry_bounds_are_the_thesis_tables(rows, k, entries):
    assert table_entries_bound(rows, rows, k) == entries


@pytest.mark.parametrize("rows", [3, 5, 10])
def test_ego_0_learner_has_108_weights(rows):
    env = LeakDetectionEnv(rows=rows, cols=rows, representation="ego_0")
    values = make_values(AgentConfig(), env, lanes=1)
    assert values.weights.shape == (1, 6, 18) and values.weights[0].size == 6 * 18 == 108
    assert not values.weights.any()  # weights start at 0


def test_learner_and_representation_must_match():
    with pytest.raises(ValueError, match="bins_<k>"):
        list(run(AgentConfig(learner="tabular"), {"rows": 2, "cols": 2, "representation": "ego_0"}, 0))
    with pytest.raises(ValueError, match="continuous"):
        list(run(AgentConfig(), {"rows": 2, "cols": 2, "representation": "bins_3"}, 0))


def test_tabular_table_is_sparse_and_within_the_bound():
    kw = {"rows": 2, "cols": 2, "representation": "bins_3", "max_steps": 100}
    rows = list(run(AgentConfig(learner="tabular", gamma=1.0), kw, 0, Protocol(200, 100, 0)))
    entries = [r["table_entries"] for r in rows if r["kind"] == "learning"]
    assert 0 < entries[0] <= entries[1] < table_entries_bound(2, 2, 3)
    assert entries[1] % 6 == 0


# --- compiled features == the env's representations ---------------------------------------

@pytest.mark.parametrize("name", ["ego_0", "ego_1", "ego_2", "ego_full", "prob", "entropy", "ego_1+t"])
@pytest.mark.parametrize(("rows", "cols"), [(3, 3), (2, 5), (1, 4)])
def test_compiled_features_equal_the_representation(name, rows, cols):
    rep = make_representation(name, rows, cols, max_steps=1000)
    rng = np.random.default_rng(7)
    belief = rng.dirichlet(np.full(rows * cols, 0.3), size=64)
    belief[:3] = np.eye(rows * cols)[0]  # saturated beliefs: entropies of exactly 0
    pos = np.stack([rng.integers(0, rows, 64), rng.integers(0, cols, 64)], axis=1)
    t = rng.integers(0, 1000, 64)
    ours = compute(feature_tables(rep, rows, cols), belief, pos, t)
    np.testing.assert_allclose(ours, rep(belief, pos, t), rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize(("rows", "cols", "v"), [(3, 3, 0), (5, 5, 1), (10, 10, 2), (2, 5, 0), (1, 4, 1)])
def test_sparse_suburbs_hold_exactly_the_dense_weights(rows, cols, v):
    """Rebuilding the (cells, 8, cells) weights from the sparse tables gives the representation's own."""
    rep = make_representation(f"ego_{v}", rows, cols)
    t = feature_tables(rep, rows, cols)
    cells = rows * cols
    dense = np.zeros((cells, 8, cells))
    for h in range(cells):
        for s in range(8):
            cells_hs = t.sub_cell[t.sub_start[h, s]:t.sub_start[h, s + 1]]
            assert np.all(np.diff(cells_hs.astype(np.int64)) > 0)  # increasing: the dense sum's order
            dense[h, s, cells_hs] = t.sub_weight[t.sub_start[h, s]:t.sub_start[h, s + 1]]
    np.testing.assert_array_equal(dense, rep.suburbs)


def test_bins_have_no_table_form():
    assert feature_tables(make_representation("bins_3", 2, 2), 2, 2) is None


# --- the evaluation path -------------------------------------------------------------------

def test_evaluate_report_at_once_matches_the_closed_form():
    kw = {"rows": 2, "cols": 2, "representation": "ego_0"}
    rows = evaluate(Constant(5), kw, range(2_000))
    assert [list(r) for r in rows[:1]] == [list(ROW_KEYS)]
    assert all(r["length"] == 1 and r["sense"] == 0 and r["move"] == 0 for r in rows)
    assert all((r["outcome"] == "correct") == (r["distance"] == 0) == (r["return"] == 0.0) for r in rows)
    correct = sum(r["outcome"] == "correct" for r in rows)
    assert stats.binomtest(correct, len(rows), 1 / 4).pvalue > 1e-3  # -750 on average


def test_evaluate_aborts_and_counts_actions():
    kw = {"rows": 3, "cols": 3, "representation": "ego_0", "max_steps": 7}
    sense = evaluate(Constant(4), kw, [1, 2, 3])
    assert [(r["return"], r["length"], r["sense"], r["move"], r["outcome"], r["distance"]) for r in sense] \
        == [(-7.0 - 2000.0, 7, 7, 0, "abort", None)] * 3
    north = evaluate(Constant(0), kw, [1])
    assert north[0]["move"] == 7 and north[0]["sense"] == 0


def test_evaluate_follows_seeded_env_episodes():
    kw = {"rows": 3, "cols": 3, "representation": "ego_1", "max_steps": 20}
    agent = LinearQAgent(np.random.default_rng(0).normal(size=(6, 26)), AgentConfig(), "ego_1",
                         np.random.default_rng(5))
    rows = evaluate(agent, kw, [11, 12, 13])
    env = LeakDetectionEnv(**kw)
    twin = LinearQAgent(agent.weights, AgentConfig(), "ego_1", np.random.default_rng(5))
    for seed, row in zip([11, 12, 13], rows, strict=True):
        obs, _ = env.reset(seed=seed)
        total, done, n = 0.0, False, 0
        while not done:
            action, _ = twin.predict(obs)
            obs, reward, done, _, info = env.step(action)
            total, n = total + reward, n + 1
        assert (row["return"], row["length"], row["outcome"]) == (total, n, info["outcome"])
    # Each predictor of a batch sees what it would see alone.
    a = LinearQAgent(agent.weights, AgentConfig(), "ego_1", np.random.default_rng(9))
    b = Constant(4)
    together = evaluate_many([a, b], kw, [11, 12, 13])
    assert together[0] == evaluate(LinearQAgent(agent.weights, AgentConfig(), "ego_1",
                                                np.random.default_rng(9)), kw, [11, 12, 13])
    assert together[1] == evaluate(Constant(4), kw, [11, 12, 13])


# --- the protocol: determinism and parity --------------------------------------------------

PROTOCOL = Protocol(learning_episodes=120, test_every=50, test_episodes=8)


@pytest.mark.parametrize(("learner", "representation"), [("linear", "ego_0"), ("tabular", "bins_2")])
def test_batched_lanes_equal_sequential_runs(learner, representation):
    kw = {"rows": 3, "cols": 3, "representation": representation, "max_steps": 60}
    config = AgentConfig(learner=learner, gamma=1.0)
    seeds = [4, 9, 2]
    batched = strip_wall(run_lanes(config, kw, seeds, PROTOCOL))
    alone = [row for s in seeds for row in strip_wall(run(config, kw, s, PROTOCOL))]
    assert order(batched) == order(alone)
    learning = [r for r in batched if r["kind"] == "learning"]
    assert len(learning) == 3 * 3 and len(batched) == 3 * 3 + 3 * 3 * 8
    assert [r["episodes"] for r in learning if r["run_seed"] == 4] == [50, 50, 20]
    assert len({r["steps"] for r in learning}) > 1  # the lanes really differed


@pytest.mark.parametrize("representation", ["ego_1", "ego_1+t"])
def test_compiled_path_equals_reference_path(monkeypatch, representation):
    kw = {"rows": 2, "cols": 3, "representation": representation, "max_steps": 60}
    config = AgentConfig(gamma=1.0)
    fast = strip_wall(run_lanes(config, kw, [0, 1], PROTOCOL))
    monkeypatch.setattr(runner_module, "feature_tables", lambda *args: None)
    reference = strip_wall(run_lanes(config, kw, [0, 1], PROTOCOL))
    assert fast == reference


def test_compiled_tabular_path_equals_reference_path(monkeypatch):
    kw = {"rows": 2, "cols": 3, "representation": "bins_3", "max_steps": 60}
    config = AgentConfig(learner="tabular", gamma=0.99)
    fast = strip_wall(run_lanes(config, kw, [0, 1], PROTOCOL))
    monkeypatch.setattr(runner_module, "tabular_block", runner_module.generic_block)
    reference = strip_wall(run_lanes(config, kw, [0, 1], PROTOCOL))
    assert fast == reference
    assert any(r["table_entries"] > 6 for r in fast if r["kind"] == "learning")


def test_tabular_codes_round_trip_and_bad_input():
    values = TabularQ(2, AgentConfig(learner="tabular"), "bins_3", (2, 3, 3, 3))
    obs = np.array([[1, 2, 0, 2], [0, 0, 0, 0], [1, 2, 2, 2]])
    # Mixed radix by hand: ((1 * 3 + 2) * 3 + 0) * 3 + 2 = 47; the last is 2*3*3*3 - 1 = 53.
    assert values.codes(obs).tolist() == [47, 0, 53]
    rows = values.encode(obs, lanes=np.array([0, 0, 1]))
    assert rows.tolist() == [1, 2, 3] and values.size().tolist() == [12, 6]
    assert values.encode(obs[:1], lanes=np.array([1]), insert=np.array([False])).tolist() == [0]
    states, lane_rows = values.lane_entries(0)
    assert states.tolist() == obs[:2].tolist() and lane_rows.tolist() == [1, 2]
    with pytest.raises(ValueError, match="nvec"):
        values.codes(np.array([[2, 0, 0, 0]]))
    with pytest.raises(ValueError, match="2\\*\\*63"):
        TabularQ(1, AgentConfig(learner="tabular"), "bins_2", (10, 10) + (2,) * 100)


@pytest.mark.parametrize(("learner", "representation"), [("linear", "ego_0"), ("tabular", "bins_2")])
def test_a_step_budget_cuts_blocks_at_exactly_that_many_steps(monkeypatch, learner, representation):
    kw = {"rows": 3, "cols": 3, "representation": representation, "max_steps": 80}
    config = AgentConfig(learner=learner, gamma=1.0)
    protocol = Protocol(learning_steps=1000, test_every_steps=400, test_episodes=4)
    assert [q[1] for q in protocol.quotas] == [400, 400, 200]
    rows = strip_wall(run_lanes(config, kw, [3, 8], protocol))
    learning = [r for r in rows if r["kind"] == "learning"]
    assert [r["steps"] for r in learning] == [400, 400, 400, 400, 200, 200]
    assert [r["learning_steps"] for r in learning if r["run_seed"] == 8] == [400, 800, 1000]
    for r in learning:  # episodes end by report or abort; the one running at the quota is cut
        assert r["episodes"] == r["correct"] + r["wrong"] + r["aborted"]
    totals = {r["learning_episodes"] for r in learning if r["block"] == 3}
    assert len(totals) == 2  # the two runs played different numbers of episodes
    alone = strip_wall(run(config, kw, 8, protocol))
    assert order([r for r in rows if r["run_seed"] == 8]) == order(alone)
    def reference(env, values, feats, *args):
        return runner_module.generic_block(env, values, *args)

    monkeypatch.setattr(runner_module, "linear_block", reference)
    monkeypatch.setattr(runner_module, "tabular_block", runner_module.generic_block)
    assert strip_wall(run_lanes(config, kw, [3, 8], protocol)) == rows


def test_a_step_budget_needs_a_block_size():
    with pytest.raises(ValueError, match="test_every_steps"):
        Protocol(learning_steps=100)
    with pytest.raises(ValueError, match="learning_steps"):
        Protocol(learning_steps=-1, test_every_steps=10)


@pytest.mark.parametrize("representation", ["ego_1", "prob", "ego_0+t"])
def test_compiled_test_block_equals_evaluate_many(representation):
    kw = {"rows": 3, "cols": 3, "representation": representation, "max_steps": 40}
    env = LeakDetectionEnv(**kw)
    values = LinearQ(env.representation.size, 3, AgentConfig(), representation)
    values.weights[:] = np.random.default_rng(7).normal(size=values.weights.shape)
    values.weights[1] = 0.0  # lane 1 ties everywhere: every decision uses its tie-break draw
    seeds = list(range(1_000_000, 1_000_012))
    ours_rngs = [np.random.default_rng(s) for s in (1, 2, 3)]
    their_rngs = [np.random.default_rng(s) for s in (1, 2, 3)]
    feats = feature_tables(env.representation, 3, 3)
    ours = runner_module.linear_test_block(env, values, feats, ours_rngs, seeds)
    theirs = evaluate_many([values.agent(i, r) for i, r in enumerate(their_rngs)], kw, seeds)
    assert ours == theirs
    assert {r["outcome"] for rows in ours for r in rows} >= {"abort", "wrong"}
    assert [r.random() for r in ours_rngs] == [r.random() for r in their_rngs]


def test_same_seed_same_rows_and_seeds_differ():
    kw = {"rows": 2, "cols": 2, "representation": "ego_0", "max_steps": 60}
    config = AgentConfig(gamma=0.99)
    first = strip_wall(run(config, kw, 5, PROTOCOL))
    assert first == strip_wall(run(config, kw, 5, PROTOCOL))
    other = strip_wall(run(config, kw, 6, PROTOCOL))
    assert [r["steps"] for r in first if r["kind"] == "learning"] != \
        [r["steps"] for r in other if r["kind"] == "learning"]
    # Test episodes come from the shared bank: the same worlds in every run and block.
    for rows in (first, other):
        tests = [r for r in rows if r["kind"] == "test"]
        assert [r["episode_seed"] for r in tests] == list(PROTOCOL.test_seeds()) * 3


def test_learning_episodes_are_not_test_episodes():
    bank = Protocol().test_seeds()
    root, _, _ = lane_streams(bank[0])  # a run seed that collides with a bank seed
    assert root != core.root_key(bank[0])
    assert lane_streams(3)[0] == lane_streams(3)[0] and lane_streams(3)[0] != lane_streams(4)[0]


def test_rows_have_the_documented_fields():
    kw = {"rows": 2, "cols": 2, "representation": "ego_0", "max_steps": 30}
    rows = list(run(AgentConfig(epsilon=0.0), kw, 0, Protocol(10, 10, 2, test_at_start=True)))
    assert [(r["kind"], r["block"]) for r in rows] == [("test", 0)] * 2 + [("learning", 1)] + [("test", 1)] * 2
    learning = rows[2]
    assert learning["learning_episodes"] == 10 == learning["episodes"]
    assert learning["learning_steps"] == learning["steps"] > 0
    assert math.isfinite(learning["weight_norm"]) and learning["wall_s"] >= 0
    assert learning["correct"] + learning["wrong"] + learning["aborted"] == 10
    assert rows[3]["learning_steps"] == learning["steps"] and rows[0]["learning_steps"] == 0
    assert set(ROW_KEYS) <= set(rows[0])


@pytest.mark.parametrize(("learner", "representation"),
                         [("linear", "ego_1"), ("linear", "ego_0+t"), ("tabular", "bins_3")])
def test_saved_agent_replays_its_test_block(tmp_path, learner, representation):
    kw = {"rows": 2, "cols": 2, "representation": representation, "max_steps": 40}
    saved = {}

    def keep(block, agents):
        path = tmp_path / f"lane1_block{block}.npz"
        agents[1].save(path)
        saved[block] = (path, copy.deepcopy(agents[1].rng))

    rows = list(run_lanes(AgentConfig(learner=learner, gamma=1.0), kw, [0, 1], PROTOCOL, after_block=keep))
    assert sorted(saved) == [1, 2, 3]
    cls = LinearQAgent if learner == "linear" else TabularQAgent
    for block, (path, rng) in saved.items():
        ours = [{k: r[k] for k in ROW_KEYS} for r in rows
                if r["kind"] == "test" and r["block"] == block and r["run_seed"] == 1]
        assert evaluate(cls.load(path, rng), kw, PROTOCOL.test_seeds()) == ours


# --- learning on a task with a known answer ------------------------------------------------

def test_linear_learner_finds_the_optimal_policy_of_a_nearly_noiseless_task():
    # 1x2 grid, rho = 0 (gas only at the leak), sensors that almost never lie: after one
    # action the fixed sensors reveal the leak, so the optimum is one step then report
    # (return about -1), against -500 for reporting at once. gamma = 1: the undiscounted task.
    kw = {"rows": 1, "cols": 2, "representation": "ego_0", "max_steps": 50,
          "scenario": NOISELESS, "nature": NOISELESS, "rho": 0.0}
    rows = list(run_lanes(AgentConfig(gamma=1.0), kw, [0, 1, 2, 3], Protocol(2_000, 500, 50)))
    last = [r for r in rows if r["kind"] == "test" and r["block"] == 4]
    assert report_at_once(1, 2) == -500.0
    assert np.mean([r["outcome"] == "correct" for r in last]) >= 0.95
    assert np.mean([r["return"] for r in last]) > -60.0
    assert np.mean([r["length"] for r in last]) < 4.0


# --- the command line ----------------------------------------------------------------------

def test_command_line_prints_a_summary_and_writes_rows(tmp_path, capsys):
    out = tmp_path / "rows.csv"
    status = main(["run", "--rows", "2", "--cols", "2", "--representation", "bins_2", "--runs", "2",
                   "--learning-episodes", "20", "--block", "10", "--test-episodes", "3",
                   "--max-steps", "40", "--gamma", "1", "--out", str(out)])
    text = capsys.readouterr().out
    assert status == 0
    assert "report at once: -750.0" in text and "of at most 384" in text
    lines = out.read_text().splitlines()
    assert len(lines) == 1 + 2 * 2 + 2 * 2 * 3
    assert main(["run", "--representation", "ego_0", "--learner", "tabular", "--runs", "1",
                 "--learning-episodes", "1", "--block", "1", "--test-episodes", "0"]) == 2


def test_bootstrap_interval_covers_the_mean():
    values = np.array([-800.0, -760.0, -900.0, -700.0])
    low, high = bootstrap_ci(values, np.random.default_rng(0))
    assert -900.0 <= low < values.mean() < high <= -700.0
    assert bootstrap_ci(np.full(5, -3000.0), np.random.default_rng(0)) == (-3000.0, -3000.0)


def _unfreed_nrt_allocations(fn):
    """(allocations, meminfos) that ``fn``'s compiled code made and did not free (after a warm-up call)."""
    from numba.core.runtime import _nrt_python, rtsys

    fn()
    gc.collect()
    _nrt_python.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats()
        fn()
        gc.collect()
        after = rtsys.get_allocation_stats()
    finally:
        _nrt_python.memsys_disable_stats()
    return (after.alloc - before.alloc - (after.free - before.free),
            after.mi_alloc - before.mi_alloc - (after.mi_free - before.mi_free))


@pytest.mark.parametrize(("learner", "representation"), [("linear", "ego_1"), ("tabular", "bins_2")])
def test_uncounted_kernels_free_what_they_allocate(learner, representation):
    # The learning and test loops run without reference counting (leak_env.kernels.no_refcount):
    # an array a counted callee returned to them would never be freed. 6x6 also takes the
    # grouped belief.
    for side in (3, 6):
        kw = dict(rows=side, cols=side, representation=representation, max_steps=200)
        protocol = Protocol(learning_episodes=40, test_every=20, test_episodes=5)
        assert _unfreed_nrt_allocations(
            lambda: list(run_lanes(AgentConfig(learner=learner), kw, [0, 1, 2], protocol))  # noqa: B023
        ) == (0, 0)


@pytest.mark.parametrize("num_envs", [3, 64])
def test_uncounted_env_step_frees_what_it_allocates(num_envs):
    # The serial step kernel is uncounted; 64 envs take the parallel one, whose chunks are.
    from leak_env.vector import LeakDetectionVectorEnv

    env = LeakDetectionVectorEnv(num_envs, rows=6, cols=6, max_steps=30)
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def steps():
        for _ in range(40):
            env.step(rng.choice(6, size=num_envs, p=[0.19] * 5 + [0.05]))

    assert _unfreed_nrt_allocations(steps) == (0, 0)


@pytest.mark.parametrize("cells", [9, 25, 100])
def test_entropy_features_equal_the_scalar_binary_entropy(cells):
    # 25 and 100 cells take the vectorised loop, which must fall back where a belief is 0, 1 or
    # subnormal.
    from thesis_agents import _kernels

    assert 9 < _kernels.VECTOR_ENTROPY_CELLS <= 25
    rng = np.random.default_rng(cells)
    beliefs = [rng.dirichlet(np.full(cells, a)) for a in (0.05, 0.3, 3.0) for _ in range(50)]
    for edge in ([0.0], [1.0], [1e-310], [1.0 - 2.0**-53, 2.0**-53]):
        b = rng.dirichlet(np.ones(cells))
        b[: len(edge)] = edge
        beliefs.append(b)
    for b in beliefs:
        g = np.full(cells + 1, np.nan)
        _kernels._entropies(b, g)
        want = np.array([_kernels._entropy(p) for p in b])
        assert np.array_equal(g[:cells].view(np.uint64), want.view(np.uint64))
