"""The native vector env against single envs and Gymnasium's SyncVectorEnv."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import leak_env
from tests.leak_env.envs import ENV_ID, SENSORS, make


def _random_actions(rng, size):
    return rng.choice(6, size=size, p=[0.15, 0.15, 0.15, 0.15, 0.25, 0.15]).astype(np.int64)


VECTOR_KW = dict(rows=2, cols=3, representation="ego_1", max_steps=7)


def test_make_vec_is_the_native_vector_env():
    vec = gym.make_vec(ENV_ID, num_envs=3, **VECTOR_KW)
    assert isinstance(vec.unwrapped, leak_env.LeakDetectionVectorEnv)
    assert vec.num_envs == 3
    assert vec.single_action_space == gym.spaces.Discrete(6)
    assert vec.observation_space.shape == (3, 26)


@pytest.mark.parametrize(("num_envs", "representation"),
                         [(1, "ego_1"), (4, "ego_1"), (4, "belief_state"), (4, "bins_4"), (4, "ego_1+t"),
                          (4, "ego_1+argmax")])
def test_vector_env_equals_single_envs(num_envs, representation):
    """Also checks the observations and infos of the envs that the vector env auto-resets: it
    computes those for the reset envs alone and splices them into the batch."""
    seed = 1000
    kwargs = {**VECTOR_KW, "representation": representation}
    vec = gym.make_vec(ENV_ID, num_envs=num_envs, **kwargs)
    singles = [gym.make(ENV_ID, **kwargs) for _ in range(num_envs)]
    vobs, vinfo = vec.reset(seed=seed)
    sobs, sinfo = zip(*(e.reset(seed=seed + i) for i, e in enumerate(singles)), strict=True)
    sobs, sinfo = list(sobs), list(sinfo)
    for i in range(num_envs):
        np.testing.assert_array_equal(vobs[i], sobs[i])
        np.testing.assert_array_equal(vinfo["leak_belief"][i], sinfo[i]["leak_belief"])
        np.testing.assert_array_equal(vinfo["position"][i], sinfo[i]["position"])
    rng = np.random.default_rng(0)
    episodes = np.zeros(num_envs, int)
    for _ in range(80):
        actions = _random_actions(rng, num_envs)
        vobs, vrew, vterm, vtrunc, vinfo = vec.step(actions)
        assert vobs.dtype == vec.single_observation_space.dtype and vrew.dtype == np.float64
        for i, env in enumerate(singles):
            obs, rew, term, trunc, info = env.step(int(actions[i]))
            assert vrew[i] == rew and vterm[i] == term
            assert not vtrunc[i] and trunc is False
            if term:
                episodes[i] += 1
                assert vinfo["_final_obs"][i]
                np.testing.assert_array_equal(vinfo["final_obs"][i], obs)
                final = vinfo["final_info"]
                assert final["_outcome"][i] and final["outcome"][i] == info["outcome"]
                np.testing.assert_array_equal(final["leak"][i], info["leak"])
                declared = (-1, -1) if info["declared"] is None else info["declared"]
                np.testing.assert_array_equal(final["declared"][i], declared)
                np.testing.assert_array_equal(final["leak_belief"][i], info["leak_belief"])
                for s in SENSORS:
                    np.testing.assert_array_equal(final["reading_counts"][s][i], info["reading_counts"][s])
                obs, info = env.reset()
            else:
                assert not vinfo.get("_final_obs", np.zeros(num_envs, bool))[i]
            np.testing.assert_array_equal(vobs[i], obs)
            np.testing.assert_array_equal(vinfo["leak_belief"][i], info["leak_belief"])
            np.testing.assert_array_equal(vinfo["soft_evidence"][i], info["soft_evidence"])
            np.testing.assert_array_equal(vinfo["position"][i], info["position"])
            assert vinfo["t"][i] == info["t"]
            for s in SENSORS:
                np.testing.assert_array_equal(vinfo["reading_counts"][s][i], info["reading_counts"][s])
    assert episodes.min() >= 3, episodes


def test_vector_env_equals_sync_vector_env():
    seed, num_envs = 77, 3
    vec = gym.make_vec(ENV_ID, num_envs=num_envs, **VECTOR_KW)
    sync = SyncVectorEnv([lambda: gym.make(ENV_ID, **VECTOR_KW) for _ in range(num_envs)],
                         autoreset_mode=AutoresetMode.SAME_STEP)
    vobs, vinfo = vec.reset(seed=seed)
    sobs, sinfo = sync.reset(seed=seed)
    np.testing.assert_array_equal(vobs, sobs)
    np.testing.assert_array_equal(vinfo["leak_belief"], sinfo["leak_belief"])
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(80):
        actions = _random_actions(rng, num_envs)
        v = vec.step(actions)
        s = sync.step(actions)
        for a, b in zip(v[:4], s[:4], strict=True):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(v[4]["leak_belief"], s[4]["leak_belief"])
        np.testing.assert_array_equal(v[4]["t"], s[4]["t"])
        for i in np.flatnonzero(v[2]):
            ended += 1
            np.testing.assert_array_equal(v[4]["final_obs"][i], s[4]["final_obs"][i])
            assert v[4]["final_info"]["outcome"][i] == s[4]["final_info"]["outcome"][i]
    assert ended >= 6


def test_vector_env_next_step_autoreset_equals_sync_vector_env():
    seed, num_envs = 5, 3
    vec = gym.make_vec(ENV_ID, num_envs=num_envs, autoreset_mode=AutoresetMode.NEXT_STEP, **VECTOR_KW)
    sync = SyncVectorEnv([lambda: gym.make(ENV_ID, **VECTOR_KW) for _ in range(num_envs)],
                         autoreset_mode=AutoresetMode.NEXT_STEP)
    np.testing.assert_array_equal(vec.reset(seed=seed)[0], sync.reset(seed=seed)[0])
    rng = np.random.default_rng(2)
    ended = 0
    for _ in range(60):
        actions = _random_actions(rng, num_envs)
        v, s = vec.step(actions), sync.step(actions)
        for a, b in zip(v[:4], s[:4], strict=True):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(v[4]["leak_belief"], s[4]["leak_belief"])
        ended += int(v[2].sum())
    assert ended >= 6


def test_vector_reset_info_matches_single_env_reset_info():
    """At reset the info must not carry end-of-episode keys: a single env's reset info has no
    'outcome', 'declared' or 'leak' (the hidden leak location), so neither may the vector env's."""
    vec = gym.make_vec(ENV_ID, num_envs=2, rows=3, cols=3)
    _, vinfo = vec.reset(seed=0)
    _, sinfo = make().reset(seed=0)
    public = {k for k in vinfo if not k.startswith("_")}
    assert public == set(sinfo), sorted(public ^ set(sinfo))
