"""The SB3 VecEnv over the batched core behaves exactly as SB3's DummyVecEnv of single envs."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.env_checker import check_env as sb3_check_env  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

from leak_env import LeakDetectionEnv  # noqa: E402
from leak_env.sb3 import LeakDetectionVecEnv  # noqa: E402


@pytest.mark.parametrize("info_mode", ["full", "lean"])
@pytest.mark.parametrize("representation", ["ego_1", "bins_3", "ego_1+t", "ego_1+argmax"])
def test_matches_dummy_vec_env(representation, info_mode):
    kw = dict(rows=3, cols=3, representation=representation, max_steps=25, info=info_mode)
    ours = LeakDetectionVecEnv(4, **kw)
    ref = DummyVecEnv([lambda: LeakDetectionEnv(**kw) for _ in range(4)])
    ours.seed(11)
    ref.seed(11)
    np.testing.assert_array_equal(ours.reset(), ref.reset())
    rng = np.random.default_rng(0)
    finished = 0
    for _ in range(250):
        actions = rng.integers(0, 6, size=4)
        ours.step_async(actions)
        ref.step_async(actions)
        obs, rew, done, info = ours.step_wait()
        obs_r, rew_r, done_r, info_r = ref.step_wait()
        np.testing.assert_array_equal(obs, obs_r)
        np.testing.assert_array_equal(rew, rew_r)
        np.testing.assert_array_equal(done, done_r)
        assert rew.dtype == np.float32 and done.dtype == np.bool_
        for i in range(4):
            assert set(info[i]) == set(info_r[i])
            if done[i]:
                finished += 1
                np.testing.assert_array_equal(info[i]["terminal_observation"], info_r[i]["terminal_observation"])
                for key in ("outcome", "declared", "leak", "t", "position") if info_mode == "full" else ("outcome",):
                    assert info[i][key] == info_r[i][key]
                if info_mode == "full":
                    np.testing.assert_array_equal(info[i]["leak_belief"], info_r[i]["leak_belief"])
    assert finished > 20  # the comparison covered many autoresets


def test_lean_info_is_the_default():
    """SB3 reads no more than the lean info; a full one cost more than the step."""
    env = LeakDetectionVecEnv(2, rows=2, cols=2)
    env.seed(0)
    env.reset()
    assert env.vector.info_mode == "lean" and env.reset_infos == [{}, {}]
    _, _, done, info = env.step(np.array([4, 5]))
    assert list(done) == [False, True]
    assert info[0] == {"TimeLimit.truncated": False}
    assert set(info[1]) == {"outcome", "declared", "leak", "terminal_observation", "TimeLimit.truncated"}


def test_terminal_observation_is_a_fresh_array():
    env = LeakDetectionVecEnv(2, rows=2, cols=2, representation="ego_0")
    env.seed(0)
    env.reset()
    env.step_async(np.array([5, 5]))
    obs, _, done, info = env.step_wait()
    assert done.all()
    term = info[0]["terminal_observation"]
    assert term is not obs and not np.shares_memory(term, obs)



@pytest.mark.parametrize("info", ["full", "lean"])
@pytest.mark.parametrize("representation", ["prob", "entropy", "ego_full", "ego_0", "ego_2", "bins_3", "ego_0+t"])
def test_sb3_env_checker(representation, info):
    """SB3's own env checker on the single env (its contract for learners), both info modes."""
    env = gym.make("LeakDetection-v0", rows=3, cols=3, representation=representation, info=info)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)
        sb3_check_env(env.unwrapped, warn=True)
