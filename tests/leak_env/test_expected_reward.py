"""Learning on the expected reward (`LeakDetectionVecEnv`'s ``report_reward``, the configs' ``train_reward``).

The check is independent of the step's code path: the vector env plays seek on bank seeds
and every episode's summed learning reward must equal the test row's ``expected_return``
(``report_reward="expected"``) or ``return`` (``"realised"``) that `leak_env.evaluation.evaluate`
gives the same policy on the same seeds; `tests/leak_env/test_expected_return.py` checks those
rows against the env's belief and Mother Nature's posterior computed by the public functions.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines import make_policy  # noqa: E402
from baselines.reference_stats import env_params  # noqa: E402
from baselines.sb3_agents import make_learning_env  # noqa: E402
from baselines.sb3_configs import DQNConfig, PPOConfig  # noqa: E402
from leak_env.evaluation import TUNING_BANK_START, evaluate  # noqa: E402
from leak_env.sb3 import LeakDetectionVecEnv  # noqa: E402

N_EPISODES = 40


def _first_episode_returns(report_reward: str, kwargs: dict, policy) -> tuple[np.ndarray, np.ndarray]:
    """Each env's first episode (env i plays bank seed ``TUNING_BANK_START + i``): summed reward, length."""
    venv = LeakDetectionVecEnv(N_EPISODES, report_reward=report_reward, **kwargs)
    venv.seed(TUNING_BANK_START)  # SB3: env i gets seed + i
    obs = venv.reset()
    total, length = np.zeros(N_EPISODES), np.zeros(N_EPISODES, np.int64)
    live = np.ones(N_EPISODES, np.bool_)
    while live.any():
        actions, _ = policy.predict(obs)
        venv.step_async(actions)
        obs, rewards, dones, _ = venv.step_wait()
        total[live] += rewards[live]
        length[live] += 1
        live &= ~dones
    return total, length


@pytest.mark.parametrize("scenario", ["corr_corr", "wrong_corr"])
@pytest.mark.parametrize("latents", ["episode", "step"])
def test_an_episodes_learning_reward_adds_up_to_its_test_rows_return(scenario, latents):
    kwargs = {"rows": 3, "cols": 3, "scenario": scenario, "representation": "belief_state",
              "max_steps": 200, "latents": latents}
    policy = make_policy("seek", 3, 3, env_params(kwargs))
    rows = evaluate(policy, kwargs, list(range(TUNING_BANK_START, TUNING_BANK_START + N_EPISODES)))
    expected, length = _first_episode_returns("expected", kwargs, policy)
    realised, length_realised = _first_episode_returns("realised", kwargs, policy)
    assert list(length) == list(length_realised) == [r["length"] for r in rows]  # the same episodes
    # float32 rewards: a report's expectation is rounded to about 6e-5 of 1000.
    assert expected == pytest.approx([r["expected_return"] for r in rows], abs=1e-3)
    assert realised == pytest.approx([r["return"] for r in rows], abs=1e-3)
    assert np.all(realised == np.round(realised))  # 0 or -1000 at a report, whole step costs
    assert np.sum(np.abs(expected - realised) > 1.0) >= N_EPISODES // 2  # most reports' rewards moved


def test_the_learning_env_of_a_config_learns_on_its_train_reward():
    kwargs = {"rows": 3, "cols": 3, "representation": "ego_0"}
    for reward in ("realised", "expected"):
        venv = make_learning_env(PPOConfig(n_envs=4, train_reward=reward), kwargs)
        while not isinstance(venv, LeakDetectionVecEnv):
            venv = venv.venv
        assert venv.report_reward == reward


def test_bad_train_rewards_are_one_line_errors_naming_the_argument():
    with pytest.raises(ValueError, match=r"^train_reward must be one of realised, expected; got 'mean'$"):
        DQNConfig(train_reward="mean")
    with pytest.raises(ValueError, match=r"^report_reward must be one of realised, expected; got 'exp'$"):
        LeakDetectionVecEnv(2, report_reward="exp", rows=3, cols=3)
    with pytest.raises(ValueError, match=r"^report_reward 'expected' needs info 'lean'; got info 'full'$"):
        LeakDetectionVecEnv(2, report_reward="expected", info="full", rows=3, cols=3)
    with pytest.raises(ValueError, match=r"^train_reward 'expected' needs vec_env 'batched' or 'auto'"):
        make_learning_env(PPOConfig(n_envs=2, train_reward="expected"), {"rows": 3, "cols": 3}, vec_env="dummy")
