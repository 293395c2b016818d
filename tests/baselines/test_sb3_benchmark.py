"""The SB3 benchmark's timing pieces: what they time is what SB3's learn runs."""

from __future__ import annotations

from dataclasses import replace

from baselines.sb3_agents import make_learning_env, make_model
from baselines.sb3_benchmark import TrainStopwatch, interleaved_rates
from baselines.sb3_configs import PPOConfig

TINY = replace(PPOConfig(), n_envs=4, n_steps=32, batch_size=64, n_epochs=1)
ENV = dict(rows=2, cols=2, representation="ego_0")


def test_the_train_stopwatch_counts_every_update_learn_runs():
    model = make_model(TINY, make_learning_env(TINY, ENV), seed=0)
    calls = []
    model.train = lambda *args, **kwargs: calls.append(args)  # stands in for PPO's update
    watch = TrainStopwatch(model)
    model.learn(3 * TINY.n_envs * TINY.n_steps)  # three rollouts, three updates
    assert len(calls) == 3 and model.train is watch and watch.seconds > 0


def test_interleaved_rates_split_a_step_into_parts_that_fit_inside_it():
    rates = interleaved_rates({"tiny": (TINY, make_learning_env(TINY, ENV))}, 2 * TINY.n_envs * TINY.n_steps, 2)
    rate, env_us, update_us = rates["tiny"]
    assert rate > 0 and env_us > 0 and update_us > 0
    assert env_us + update_us < 1e6 / rate  # the rollout's own share is what is left, positive
