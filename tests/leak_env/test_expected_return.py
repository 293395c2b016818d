"""The expected return given the readings (`leak_env.evaluation.report_adjustment`).

Three independent checks: under corr_corr it is the env's own belief of the declared cell,
replayed step by step in a single env; under a wrong DPN it is the posterior of Mother Nature's
model computed from the episode's readings by the public inference functions (not the kernels'
path); and over many episodes its mean lies inside the realised return's interval, with a
smaller variance (the tower property).
"""

from __future__ import annotations

import numpy as np
import pytest

from baselines import make_policy
from baselines.reference_stats import env_params
from leak_env import LeakDetectionEnv, leak_belief, soft_evidence, soft_evidence_per_step
from leak_env.actions import REPORT
from leak_env.evaluation import TUNING_BANK_START, bootstrap_ci, evaluate
from leak_env.model import LATENT_READINGS, SCENARIOS


def _kwargs(scenario: str, latents: str, rows: int = 3, cols: int = 3) -> dict:
    return {"rows": rows, "cols": cols, "scenario": scenario, "representation": "belief_state",
            "max_steps": 200, "latents": latents}


def _replay(kwargs: dict, seed: int, policy) -> tuple[dict, dict, int, int]:
    """One episode in the single env: the info before its last action and after it, that action, its length."""
    env = LeakDetectionEnv(**kwargs)
    obs, info = env.reset(seed=seed)
    steps = 0
    while True:
        action = int(policy.predict(obs)[0])
        before = info
        obs, _, terminated, _, info = env.step(action)
        steps += 1
        if terminated:
            return before, info, action, steps


@pytest.mark.parametrize("latents", LATENT_READINGS)
def test_under_the_correct_model_it_is_the_belief_of_the_declared_cell_minus_the_steps(latents):
    kwargs = _kwargs("corr_corr", latents)
    policy = make_policy("seek", 3, 3, env_params(kwargs))
    seeds = list(range(TUNING_BANK_START, TUNING_BANK_START + 40))
    rows = evaluate(policy, kwargs, seeds)
    reports = 0
    for row, seed in zip(rows, seeds, strict=True):
        before, after, action, steps = _replay(kwargs, seed, policy)
        assert steps == row["length"]
        if action != REPORT:  # an abort keeps its realised return
            assert row["expected_return"] == row["return"]
            continue
        reports += 1
        y, x = after["declared"]
        p = before["leak_belief"][y, x]  # the belief the report was made on
        assert row["expected_return"] == pytest.approx(-1000.0 * (1.0 - p) - (steps - 1), abs=1e-9)
    assert reports >= 30


@pytest.mark.parametrize("latents", LATENT_READINGS)
def test_under_a_wrong_dpn_it_uses_mother_natures_posterior_not_the_agents(latents):
    kwargs = _kwargs("wrong_corr", latents)
    policy = make_policy("seek", 3, 3, env_params(kwargs))
    seeds = list(range(TUNING_BANK_START, TUNING_BANK_START + 30))
    rows = evaluate(policy, kwargs, seeds)
    differs = 0
    for row, seed in zip(rows, seeds, strict=True):
        before, after, action, steps = _replay(kwargs, seed, policy)
        if action != REPORT:
            continue
        # Mother Nature's posterior from the readings, with the public functions of the true model.
        if latents == "step":
            z = soft_evidence_per_step(before["reading_histograms"], "corr_corr")
        else:
            z = soft_evidence(before["reading_counts"], "corr_corr")
        y, x = after["declared"]
        p = leak_belief(z)[y, x]
        assert row["expected_return"] == pytest.approx(-1000.0 * (1.0 - p) - (steps - 1), abs=1e-6)
        differs += abs(p - before["leak_belief"][y, x]) > 1e-3  # the wrong DPN's belief is another number
    assert differs >= 10


def test_an_abort_keeps_its_realised_return():
    kwargs = {**_kwargs("corr_corr", "episode"), "max_steps": 7}
    policy = make_policy("wait", 3, 3, env_params(kwargs), senses=50)  # never reports within 7 steps
    rows = evaluate(policy, kwargs, [TUNING_BANK_START, TUNING_BANK_START + 1])
    assert [r["outcome"] for r in rows] == ["abort", "abort"]
    assert [r["expected_return"] for r in rows] == [r["return"] for r in rows] == [-2007.0, -2007.0]


@pytest.mark.parametrize("latents", LATENT_READINGS)
@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_its_mean_is_the_returns_and_its_variance_smaller(scenario, latents):
    # 20,000 episodes of seek on 2x2 (seconds): the tower property says both means estimate the
    # same expectation; the expected return drops the report's Bernoulli noise.
    kwargs = _kwargs(scenario, latents, 2, 2)
    policy = make_policy("seek", 2, 2, env_params(kwargs))
    rows = evaluate(policy, kwargs, range(TUNING_BANK_START, TUNING_BANK_START + 20_000))
    ret = np.array([r["return"] for r in rows])
    expected = np.array([r["expected_return"] for r in rows])
    low, high = bootstrap_ci(ret, np.random.default_rng(0), draws=2000)
    assert low <= expected.mean() <= high
    assert expected.var() < 0.8 * ret.var()
