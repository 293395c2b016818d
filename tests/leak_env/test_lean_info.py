"""``info="lean"``: the same episodes as the full info, with only the end-of-episode fields;
and the env arguments, defined once (`leak_env.env.ENV_ARGS`), reach every env class."""

from __future__ import annotations

from dataclasses import fields

import gymnasium as gym
import numpy as np
import pytest

from leak_env import LeakDetectionEnv, LeakDetectionVectorEnv
from leak_env.env import ENV_ARGS, MODEL_ARGS
from leak_env.model import ModelParams

END_KEYS = ("outcome", "declared", "leak")
KW = dict(rows=3, cols=2, scenario="wrong_corr", representation="ego_1", max_steps=12)


def _actions(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    return np.where(rng.random(shape) < 0.1, 5, rng.integers(0, 5, shape))


def test_single_env_lean_info_same_episodes():
    full, lean = LeakDetectionEnv(**KW), LeakDetectionEnv(**KW, info="lean")
    rng = np.random.default_rng(0)
    (of, inf_f), (ol, inf_l) = full.reset(seed=3), lean.reset(seed=3)
    assert inf_l == {} and "leak_belief" in inf_f
    ends = 0
    for a in _actions(rng, (400,)):
        of, rf, tf, uf, inf_f = full.step(int(a))
        ol, rl, tl, ul, inf_l = lean.step(int(a))
        np.testing.assert_array_equal(ol, of)
        assert (rl, tl, ul) == (rf, tf, uf)
        assert inf_l == ({k: inf_f[k] for k in END_KEYS} if tf else {})
        if tf:
            ends += 1
            full.reset(), lean.reset()
    assert ends > 10


@pytest.mark.parametrize("mode", ["SameStep", "NextStep"])
def test_vector_env_lean_info_same_episodes(mode):
    n = 7
    full = LeakDetectionVectorEnv(n, autoreset_mode=mode, **KW)
    lean = LeakDetectionVectorEnv(n, autoreset_mode=mode, info="lean", **KW)
    (of, _), (ol, inf_l) = full.reset(seed=1), lean.reset(seed=1)
    np.testing.assert_array_equal(ol, of)
    assert inf_l == {}
    rng = np.random.default_rng(2)
    ends = 0
    for a in _actions(rng, (120, n)):
        of, rf, tf, uf, inf_f = full.step(a)
        ol, rl, tl, ul, inf_l = lean.step(a)
        for ours, theirs in ((ol, of), (rl, rf), (tl, tf), (ul, uf)):
            np.testing.assert_array_equal(ours, theirs)
        ends += int(tf.sum())
        if mode == "SameStep":
            end_f, end_l = inf_f.get("final_info", {}), inf_l.get("final_info", {})
        else:
            end_f, end_l = inf_f, inf_l
        assert set(end_l) == ({k for key in END_KEYS for k in (key, f"_{key}")} if tf.any() else set())
        for key in END_KEYS if tf.any() else ():
            np.testing.assert_array_equal(end_l[f"_{key}"], tf)
            np.testing.assert_array_equal(end_l[key][tf], end_f[key][tf])
        if mode == "SameStep" and tf.any():
            assert set(inf_l) == {"final_obs", "_final_obs", "final_info", "_final_info"}
            for i in np.flatnonzero(tf):
                np.testing.assert_array_equal(inf_l["final_obs"][i], inf_f["final_obs"][i])
        elif mode == "SameStep":
            assert inf_l == {}
    assert ends > 20


def test_sb3_vec_env_lean_info_same_episodes():
    pytest.importorskip("stable_baselines3")
    from leak_env.sb3 import LeakDetectionVecEnv

    n = 5
    full, lean = LeakDetectionVecEnv(n, info="full", **KW), LeakDetectionVecEnv(n, **KW)
    assert lean.vector.info_mode == "lean"  # the SB3 VecEnv's default
    full.seed(4), lean.seed(4)
    np.testing.assert_array_equal(lean.reset(), full.reset())
    rng = np.random.default_rng(6)
    ends = 0
    for a in _actions(rng, (100, n)):
        of, rf, df, inf_f = full.step(a)
        ol, rl, dl, inf_l = lean.step(a)
        for ours, theirs in ((ol, of), (rl, rf), (dl, df)):
            np.testing.assert_array_equal(ours, theirs)
        for i in range(n):
            keep = ("TimeLimit.truncated", *END_KEYS) if df[i] else ("TimeLimit.truncated",)
            assert {k: v for k, v in inf_l[i].items() if k != "terminal_observation"} == {k: inf_f[i][k] for k in keep}
            if df[i]:
                np.testing.assert_array_equal(inf_l[i]["terminal_observation"], inf_f[i]["terminal_observation"])
        ends += int(df.sum())
    assert ends > 10


@pytest.mark.parametrize("build", [
    lambda **kw: LeakDetectionEnv(**kw),
    lambda **kw: LeakDetectionVectorEnv(2, **kw),
    lambda **kw: gym.make("LeakDetection-v0", **kw),
])
def test_bad_info_and_unknown_arguments_are_named(build):
    with pytest.raises(ValueError, match=r"info 'short' is unknown; choose 'full' or 'lean'"):
        build(info="short")
    with pytest.raises(TypeError, match=r"unknown arguments \['colls'\]; it takes rows, cols"):
        build(colls=3)


def test_every_model_field_is_an_argument_of_every_env():
    """`ENV_ARGS` holds every `ModelParams` number, and each env class passes it through."""
    numbers = {f.name for f in fields(ModelParams)} - {"dpn", "nature"}
    assert set(MODEL_ARGS) == numbers and set(MODEL_ARGS) <= set(ENV_ARGS)
    changed = {"max_steps": 7, "p": 0.9, "rho": 0.3, "step_reward": -2.0, "wrong_report_reward": -10.0,
               "correct_report_reward": 1.0, "abort_reward": -5.0}
    changed = {k: v for k, v in changed.items() if k in numbers}
    envs = [LeakDetectionEnv(**changed), LeakDetectionVectorEnv(3, **changed)]
    try:
        from leak_env.sb3 import LeakDetectionVecEnv
        envs.append(LeakDetectionVecEnv(2, **changed).vector)
    except ImportError:
        pass
    for env in envs:
        for key, value in changed.items():
            assert getattr(env.params, key) == value, (type(env).__name__, key)
