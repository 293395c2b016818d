"""Every validation error is a ValueError whose message names the offending argument."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

import leak_env

ENV_ID = "LeakDetection-v0"
SCENARIO_NAMES = ["corr_corr", "corr_soft", "corr_hard", "wrong_corr", "wrong_soft", "wrong_hard"]


def raises_naming(name: str):
    """pytest.raises(ValueError) whose message contains ``name`` as a whole word."""
    return pytest.raises(ValueError, match=rf"(?<![\w\[]){re.escape(name)}(?![\w])")


def counts(value=1, shape=(2, 1, 1)):
    return {s: np.full(shape, value) for s in ("ion", "cond", "mems")}


# ---------------------------------------------------------------- scenario and representation


@pytest.mark.parametrize("build", [
    lambda: gym.make(ENV_ID, scenario="bogus"),
    lambda: leak_env.LeakDetectionEnv(scenario="corr"),
    lambda: gym.make_vec(ENV_ID, num_envs=2, scenario="Corr_Corr"),
    lambda: leak_env.soft_evidence(counts(), "bogus"),
])
def test_unknown_scenario_lists_the_valid_names(build):
    with pytest.raises(ValueError, match="scenario") as err:
        build()
    for name in SCENARIO_NAMES:
        assert name in str(err.value)


@pytest.mark.parametrize("name", ["bogus", "ego_x", "bins_1", "bins_0", "ego_-1", "bins_", "ego", "Prob", ""])
def test_unknown_representation(name):
    with pytest.raises(ValueError, match="representation"):
        gym.make(ENV_ID, representation=name)
    with pytest.raises(ValueError, match="representation"):
        leak_env.representation_size(name, 3, 3)
    with pytest.raises(ValueError, match="representation"):
        gym.make_vec(ENV_ID, num_envs=2, representation=name)


def test_unknown_representation_lists_the_valid_names():
    with pytest.raises(ValueError) as err:
        leak_env.make_representation("ego_x", 3, 3)
    for name in ("prob", "entropy", "ego_full", "ego_", "bins_"):
        assert name in str(err.value)


# ---------------------------------------------------------------- grid and model numbers


@pytest.mark.parametrize("kwargs,name", [
    ({"rows": 0}, "rows"),
    ({"cols": -1}, "cols"),
    ({"rows": 2.5}, "rows"),
    ({"cols": True}, "cols"),
    ({"p": 0}, "p"),
    ({"p": 0.0}, "p"),
    ({"p": 1.5}, "p"),
    ({"p": -0.2}, "p"),
    ({"p": float("nan")}, "p"),
    ({"rho": -0.1}, "rho"),
    ({"rho": 1.1}, "rho"),
    ({"rho": float("nan")}, "rho"),
    ({"max_steps": 0}, "max_steps"),
    ({"max_steps": -5}, "max_steps"),
    ({"max_steps": 2.0}, "max_steps"),
    ({"step_reward": float("inf")}, "step_reward"),
    ({"wrong_report_reward": float("nan")}, "wrong_report_reward"),
    ({"abort_reward": "big"}, "abort_reward"),
])
def test_bad_env_arguments(kwargs, name):
    with raises_naming(name):
        gym.make(ENV_ID, **kwargs)
    with raises_naming(name):
        leak_env.LeakDetectionEnv(**kwargs)
    with raises_naming(name):
        gym.make_vec(ENV_ID, num_envs=2, **kwargs)


@pytest.mark.parametrize("field", ["latent", "ion", "cond", "mems"])
@pytest.mark.parametrize("index", [0, 1])
@pytest.mark.parametrize("bad", [0.0, 1.0, 1.2, -0.3, float("nan")])
def test_sensor_model_probabilities_strictly_inside_unit_interval(field, index, bad):
    pair = [0.5, 0.5]
    pair[index] = bad
    with pytest.raises(ValueError, match=re.escape(f"{field}[{index}]")):
        leak_env.SensorModel(**{field: tuple(pair)})
    with pytest.raises(ValueError, match=re.escape(f"{field}[{index}]")):
        leak_env.SensorModel(structure="direct", **{field: tuple(pair)})


def test_sensor_model_other_errors():
    with raises_naming("structure"):
        leak_env.SensorModel(structure="monolithic")
    with raises_naming("ion"):
        leak_env.SensorModel(ion=(0.5,))
    with raises_naming("nature"):
        gym.make(ENV_ID, nature=leak_env.SCENARIOS["wrong_corr"])  # Mother Nature must be causal


def test_custom_sensor_model_is_accepted():
    model = leak_env.SensorModel(ion=(0.55, 0.45), cond=(0.7, 0.3), name="mine")
    env = gym.make(ENV_ID, rows=2, cols=2, scenario=model)
    env.reset(seed=0)
    env.step(4)


def test_numpy_scalar_contamination_parameters_are_accepted():
    """In-range NumPy scalars are valid p, rho and reward constants (max_steps already accepts NumPy
    integers); rejecting them says "p must lie in (0, 1]; got np.float32(0.5)", which is false."""
    leak_env.LeakDetectionEnv(rows=2, cols=2, p=np.float32(0.5), rho=np.float32(0.25))
    leak_env.LeakDetectionEnv(rows=2, cols=2, p=np.int64(1), rho=np.int64(0))
    leak_env.LeakDetectionEnv(rows=2, cols=2, step_reward=np.float32(-1.0), abort_reward=np.int64(-2000))
    leak_env.leak_belief(np.full((2, 2), 0.5), p=np.float32(0.5), rho=np.float32(0.25))


# ---------------------------------------------------------------- actions


@pytest.mark.parametrize("action", [6, -1, 2.5, np.int64(7), np.float64(1.0), "1", [1], None])
def test_bad_action(action):
    env = gym.make(ENV_ID, rows=2, cols=2)
    env.reset(seed=0)
    with raises_naming("action"):
        env.step(action)
    # The failed step changed nothing: the next valid step is step 1.
    assert env.step(4)[4]["t"] == 1


def test_numpy_integer_actions_are_accepted():
    env = gym.make(ENV_ID, rows=2, cols=2)
    env.reset(seed=0)
    for a in (np.int64(4), np.int32(1), np.array(2), np.uint8(3)):
        env.step(a)


# ---------------------------------------------------------------- vector env


@pytest.mark.parametrize("num_envs", [0, -2, 1.5])
def test_bad_num_envs(num_envs):
    with raises_naming("num_envs"):
        gym.make_vec(ENV_ID, num_envs=num_envs)
    with raises_naming("num_envs"):
        leak_env.LeakDetectionVectorEnv(num_envs=num_envs)


@pytest.mark.parametrize("actions", [
    np.zeros(2, np.int64), np.zeros(4, np.int64), np.zeros((3, 1), np.int64), np.zeros(3),
    np.array([0, 1, 6]), np.array([-1, 0, 0]), 4,
])
def test_bad_vector_actions(actions):
    vec = gym.make_vec(ENV_ID, num_envs=3, rows=2, cols=2)
    vec.reset(seed=0)
    with raises_naming("actions"):
        vec.step(actions)


def test_bad_vector_seed_and_autoreset_mode():
    vec = gym.make_vec(ENV_ID, num_envs=3, rows=2, cols=2)
    with raises_naming("seed"):
        vec.reset(seed=[1, 2])
    with raises_naming("autoreset_mode"):
        gym.make_vec(ENV_ID, num_envs=2, autoreset_mode="sometimes")


# ---------------------------------------------------------------- inference functions


def test_leak_belief_validation():
    z = np.full((2, 2), 0.5)
    with raises_naming("p"):
        leak_env.leak_belief(z, p=0.0)
    with raises_naming("p"):
        leak_env.leak_belief(z, p=1.5)
    with raises_naming("rho"):
        leak_env.leak_belief(z, rho=-0.1)
    with raises_naming("rho"):
        leak_env.leak_belief(z, rho=1.1)
    for bad in (np.full((2, 2), 1.5), np.full((2, 2), -0.1), np.full((2, 2), np.nan), np.full(4, 0.5),
                np.zeros((0, 3))):
        with raises_naming("z"):
            leak_env.leak_belief(bad)


def test_soft_evidence_validation():
    with pytest.raises(ValueError, match="counts"):
        leak_env.soft_evidence({"ion": np.zeros((2, 1, 1), int)})
    with pytest.raises(ValueError, match="counts"):
        leak_env.soft_evidence(counts(-1))
    with pytest.raises(ValueError, match="counts"):
        leak_env.soft_evidence(counts(shape=(3, 1, 1)))
    with pytest.raises(ValueError, match="counts"):
        leak_env.soft_evidence({"ion": np.zeros((2, 1, 1)), "cond": np.zeros((2, 1, 2)), "mems": np.zeros((2, 1, 1))})


def test_table_entries_bound_validation():
    for k in (1, 0, 2.0):
        with raises_naming("k"):
            leak_env.table_entries_bound(2, 2, k)
    with raises_naming("rows"):
        leak_env.table_entries_bound(0, 2, 3)


def test_render_mode_validation():
    with raises_naming("render_mode"):
        leak_env.LeakDetectionEnv(render_mode="bogus")
    with pytest.raises(ValueError, match="render"):
        leak_env.LeakDetectionVectorEnv(num_envs=2, render_mode="rgb_array")


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1.5, 2**40, 2**62])
def test_soft_evidence_rejects_non_integer_non_finite_and_huge_counts(bad):
    """NaN or inf counts gave all-NaN, 1.5 was taken as a count and 2**62 true Ion readings gave
    0.5 (the log-ratio's cancellation): each is a ValueError naming counts."""
    arrays = counts(0, (2, 1, 1))
    arrays = {s: a.astype(np.float64) for s, a in arrays.items()}
    arrays["ion"][0, 0, 0] = bad
    with pytest.raises(ValueError, match="counts"):
        leak_env.soft_evidence(arrays)
    huge = {s: np.zeros((2, 1, 1), np.int64) for s in ("ion", "cond", "mems")}
    huge["ion"][0, 0, 0] = 2**62
    with pytest.raises(ValueError, match="counts"):
        leak_env.soft_evidence(huge)


def test_soft_evidence_takes_integral_floats_and_large_valid_counts():
    exact = leak_env.soft_evidence({s: np.full((2, 1, 1), 3) for s in ("ion", "cond", "mems")})
    floats = leak_env.soft_evidence({s: np.full((2, 1, 1), 3.0) for s in ("ion", "cond", "mems")})
    assert exact == floats
    big = {s: np.zeros((2, 1, 1), np.int64) for s in ("ion", "cond", "mems")}
    big["ion"][0, 0, 0] = 2**32
    assert abs(leak_env.soft_evidence(big)[0, 0] - 2 / 3) < 1e-6


def test_sb3_vec_env_rejects_non_integer_actions():
    """step_async([2.7, 4.9, 0.2, 1.5]) truncated the floats to actions 2, 4, 0, 1."""
    pytest.importorskip("stable_baselines3")
    from leak_env.sb3 import LeakDetectionVecEnv

    vec = LeakDetectionVecEnv(4, rows=2, cols=2)
    vec.reset()
    for bad in ([2.7, 4.9, 0.2, 1.5], [0, 1, 2, 6], [0, 1, 2]):
        with raises_naming("actions"):
            vec.step_async(bad)
    vec.step_async(np.array([0, 1, 4, 3]))
    vec.step_wait()


@pytest.mark.parametrize("shape", [(10**6, 1), (200, 200)])
def test_a_grid_too_big_for_memory_is_refused_up_front(shape, monkeypatch):
    """rows=10**6 or 200x200 crashed with a numpy MemoryError after seconds; the error now
    comes first and says how much memory the grid needs."""
    from leak_env import core

    monkeypatch.setattr(core, "_physical_memory", lambda: 16 * 2**30)
    with pytest.raises(ValueError, match=r"rows x cols = .* needs about [\d.,]+ GiB"):
        leak_env.LeakDetectionEnv(rows=shape[0], cols=shape[1])
    with pytest.raises(ValueError, match="GiB"):
        leak_env.LeakDetectionVectorEnv(num_envs=2, rows=shape[0], cols=shape[1])
