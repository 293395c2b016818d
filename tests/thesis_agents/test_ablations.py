"""The learners' options beyond the thesis: double Q-learning and a learning-phase deadline."""

import numpy as np
import pytest

from thesis_agents import AgentConfig, Protocol, run_lanes
from thesis_agents import runner as runner_module
from thesis_agents.linear import LinearQ

from .test_thesis_agents import strip_wall

PROTOCOL = Protocol(learning_episodes=120, test_every=50, test_episodes=8)


def test_double_q_update_by_hand():
    values = LinearQ(2, lanes=1, config=AgentConfig(gamma=0.5, alpha=0.1, double_q=True), representation="test")
    values.halves[0, 0, 0] = [1.0, 0.0]  # half 0: action 0 is its argmax at x' ...
    values.halves[0, 0, 1] = [0.0, 0.5]
    values.halves[1, 0, 0] = [4.0, 0.0]  # ... valued by half 1 at 4 (its own max would be action 2: 10)
    values.halves[1, 0, 2] = [10.0, 0.0]
    values.halves[0, 0, 3] = [2.0, 2.0]  # the updated action
    x, x_next = np.array([[1.0, 1.0]]), np.array([[1.0, 1.0]])
    # Update 0 moves half 0: Q0(s,3) = 4; b = argmax_b Q0(s',b) = 3 (Q0 = 1, 0.5, 0, 4) -> value Q1(s',3) = 0;
    # target = -1 + 0.5 * 0 = -1; delta = -5; theta0_3 += 0.1 * -5 * x = [1.5, 1.5].
    values.td_update(x, np.array([3]), np.array([-1.0]), np.array([False]), x_next, np.array([True]))
    np.testing.assert_allclose(values.halves[0, 0, 3], [1.5, 1.5])
    np.testing.assert_allclose(values.weights[0, 3], [0.75, 0.75])  # the mean of the halves acts
    # Update 1 moves half 1, action 1: Q1(s,1) = 0; b = argmax Q1(s',b) = 2 (10) -> Q0(s',2) = 0;
    # target = -1; theta1_1 += 0.1 * -1 * x = [-0.1, -0.1]; weights_1 = ([0, 0.5] + [-0.1, -0.1]) / 2.
    values.td_update(x, np.array([1]), np.array([-1.0]), np.array([False]), x_next, np.array([True]))
    np.testing.assert_allclose(values.halves[1, 0, 1], [-0.1, -0.1])
    np.testing.assert_allclose(values.weights[0, 1], [-0.05, 0.2])
    assert values.updates.tolist() == [2]
    # A terminal step of half 0 uses the reward alone: theta0_0 += 0.1 * (-1000 - 1) * x.
    values.td_update(x, np.array([0]), np.array([-1000.0]), np.array([True]), x_next, np.array([True]))
    np.testing.assert_allclose(values.halves[0, 0, 0], [1.0 - 100.1, -100.1])


def test_without_double_q_there_are_no_halves():
    values = LinearQ(3, lanes=2, config=AgentConfig(), representation="test")
    assert values.halves.shape[0] == 0


@pytest.mark.parametrize("changes", [dict(double_q=True), dict(learning_max_steps=7),
                                     dict(double_q=True, learning_max_steps=12)])
def test_compiled_path_equals_reference_path_with_the_options(monkeypatch, changes):
    kw = {"rows": 2, "cols": 3, "representation": "ego_1", "max_steps": 60}
    config = AgentConfig(gamma=1.0, **changes)
    fast = strip_wall(run_lanes(config, kw, [0, 1], PROTOCOL))
    monkeypatch.setattr(runner_module, "feature_tables", lambda *args: None)
    assert strip_wall(run_lanes(config, kw, [0, 1], PROTOCOL)) == fast
    plain = strip_wall(run_lanes(AgentConfig(gamma=1.0), kw, [0, 1], PROTOCOL))
    assert plain != fast  # the option changes the run


@pytest.mark.parametrize("learner,representation", [("linear", "ego_0"), ("tabular", "bins_2")])
def test_a_learning_deadline_aborts_learning_episodes_only(learner, representation):
    kw = {"rows": 3, "cols": 3, "representation": representation, "max_steps": 200}
    config = AgentConfig(learner=learner, gamma=0.99, learning_max_steps=5)
    protocol = Protocol(learning_episodes=120, test_every=50, test_episodes=20, test_at_start=True)
    rows = list(run_lanes(config, kw, [4], protocol))
    learning = [r for r in rows if r["kind"] == "learning"]
    for r in learning:  # every learning episode lasts at most 5 steps; the aborted ones exactly 5
        assert r["steps"] <= 5 * r["episodes"] and r["steps"] >= 5 * r["aborted"]
    assert sum(r["aborted"] for r in learning) > 0
    # Block 0 tests the zero values: ties everywhere, a report 1 step in 6, so most of 20
    # episodes run past 5 steps: the test episodes keep max_steps = 200.
    start = [r["length"] for r in rows if r["kind"] == "test" and r["block"] == 0]
    assert max(start) > 5 and max(start) <= 200


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="learning_max_steps"):
        AgentConfig(learning_max_steps=-1)
    with pytest.raises(ValueError, match="double_q"):
        AgentConfig(double_q=1)
    with pytest.raises(ValueError, match="double_q is for the linear learner"):
        AgentConfig(learner="tabular", double_q=True)
    with pytest.raises(ValueError, match=r"learning_max_steps must lie in \[1, max_steps = 50\]"):
        next(run_lanes(AgentConfig(learning_max_steps=51), {"rows": 2, "cols": 2, "representation": "ego_0",
                                                            "max_steps": 50}, [0], PROTOCOL))
