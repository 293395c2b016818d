"""Evaluating any predictor on a bank of seeded episodes: one path and one row format for all.

A *predictor* is anything with Stable-Baselines3's ``predict(obs, state=None,
episode_start=None, deterministic=True) -> (actions, state)`` taking a batch of observations:
the thesis's learners, reference policies, SB3 models. `evaluate` plays episode ``j`` of the
bank as an env reset with ``seed=seeds[j]`` (so every predictor faces the same worlds and the
same fixed-sensor readings: common random numbers) and returns one row per episode.

All episodes of a bank, and of several predictors with `evaluate_many`, run as one batch over
the batched core: one ``core.step`` and one representation call per time step, and one
``predict`` call per predictor on the observations of its episodes still running.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from leak_env import core
from leak_env.actions import REPORT, SENSE
from leak_env.env import LeakDetectionEnv
from leak_env.model import ModelParams

TEST_BANK_START = 1_000_000
"""Seed of test episode 0 of the project's shared test bank: test episode ``j`` is an env reset
with seed ``TEST_BANK_START + j``. Learners' learning seeds stay below it."""
TUNING_BANK_START = 2_000_000
"""Seed of tuning episode 0: tuning (thresholds, Optuna) never sees the test bank."""

ROW_KEYS = (
    "test_episode", "episode_seed", "return", "expected_return", "length", "outcome", "sense", "move", "distance",
)
"""Keys of an evaluation row, in order; ``distance`` is None where nothing was reported."""
_CORRECT, _WRONG = core.OUTCOMES.index("correct"), core.OUTCOMES.index("wrong")


class Predictor(Protocol):
    """SB3's predictor protocol, batched: (n, features) observations -> (n,) actions."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """Return the actions for ``observation`` and the (unused here) recurrent state."""
        ...


def evaluate(
    predictor: Predictor,
    env_kwargs: Mapping[str, Any],
    seeds: Sequence[int],
    deterministic: bool = True,
) -> list[dict[str, Any]]:
    """Play one episode per seed with ``predictor``; return one row per episode, in seed order.

    Args:
        predictor: has ``predict(obs, state, episode_start, deterministic)``; it is called
            with a (n, features) batch of the observations of the episodes still running,
            in bank order. Recurrent state is not carried (``state=None`` every call).
        env_kwargs: the arguments of `LeakDetectionEnv` (rows, cols, scenario,
            representation, max_steps, ...); episodes end by a report or by the abort at
            ``max_steps``.
        seeds: the bank: episode ``j`` is the first episode of an env reset with ``seeds[j]``.
        deterministic: passed to ``predict`` (greedy test episodes: True).

    Returns:
        Rows with the keys `ROW_KEYS`: ``test_episode`` (j), ``episode_seed``, ``return``
        (undiscounted), ``length`` (actions), ``outcome`` ("correct", "wrong" or "abort"),
        ``sense`` and ``move`` (action counts), ``distance`` (Manhattan distance between the
        declared and the true leak cell, None on an abort), ``expected_return`` (the return
        with a report's realised 0 / -1000 replaced by its expectation given every reading of
        the episode, under Mother Nature's model: `report_adjustment`).
    """
    return evaluate_many([predictor], env_kwargs, seeds, deterministic)[0]


class _ActionLog:
    """A predictor that records the actions of the single episode it is evaluated on."""

    def __init__(self, predictor: Predictor) -> None:
        self.predictor, self.actions = predictor, []

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        actions, state = self.predictor.predict(observation, state, episode_start, deterministic)
        self.actions.append(int(np.asarray(actions).reshape(-1)[0]))
        return actions, state


def episode_trace(
    predictor: Predictor, env_kwargs: Mapping[str, Any], seed: int, deterministic: bool = True,
) -> dict[str, Any]:
    """The `evaluate` row of the episode of ``seed``, with ``actions`` (space separated) added.

    With the seed the actions are the whole episode: replaying them on an env reset with
    ``seed`` reproduces its beliefs, path and return (the env's random streams do not depend on
    the actions), which is how a study keeps an episode of a trained agent without the agent.
    """
    log = _ActionLog(predictor)
    (row,) = evaluate(log, env_kwargs, [seed], deterministic)
    return {**row, "actions": " ".join(map(str, log.actions))}


def evaluate_many(
    predictors: Sequence[Predictor],
    env_kwargs: Mapping[str, Any],
    seeds: Sequence[int],
    deterministic: bool = True,
) -> list[list[dict[str, Any]]]:
    """`evaluate` for several predictors on the same bank, in one batch.

    Each predictor sees only its own episodes, in the same calls and order as alone, so its
    rows (and any random stream it draws from) are those of ``evaluate(predictor, ...)``.

    Returns:
        One list of rows per predictor.
    """
    env = LeakDetectionEnv(**env_kwargs)
    params, tables, representation = env.params, env.tables, env.representation
    seeds = [int(s) for s in seeds]
    n_pred, n_seeds = len(predictors), len(seeds)
    batch = n_pred * n_seeds
    if batch == 0:
        return [[] for _ in predictors]
    full = bank_state(tables, seeds, n_pred)

    ret = np.zeros(batch)
    length = np.zeros(batch, np.int64)
    sense = np.zeros(batch, np.int64)
    move = np.zeros(batch, np.int64)
    outcome = np.zeros(batch, np.int8)
    declared = np.full(batch, -1, np.int64)
    adjust = np.zeros(batch)  # expected minus realised report reward
    leak = full.leak.copy()

    # The running episodes live in a sub-batch (`ids` maps its rows to the full batch); finished
    # ones are stepped with a harmless report until a quarter of the sub-batch has finished,
    # then dropped: copying the state on every episode end would cost more than the steps.
    ids = np.arange(batch)
    state = full
    running = np.ones(batch, np.bool_)
    owner = ids // n_seeds
    while ids.size:
        obs = representation.observe(state)
        actions = np.full(ids.size, REPORT, np.int64)
        bounds = np.searchsorted(owner[ids], np.arange(n_pred + 1))
        for p in range(n_pred):
            lo, hi = bounds[p], bounds[p + 1]
            mine = running[lo:hi]
            if mine.any():
                act, _ = predictors[p].predict(obs[lo:hi][mine], None, None, deterministic)
                actions[lo:hi][mine] = np.asarray(act, dtype=np.int64).reshape(-1)
        if actions.min() < 0 or actions.max() > REPORT:
            raise ValueError("a predictor returned an action outside 0..5")
        rewards = core.step(tables, state, actions)
        live, act = ids[running], actions[running]
        ret[live] += rewards[running]
        length[live] += 1
        sense[live] += act == SENSE
        move[live] += act < SENSE
        ended = running & (state.outcome != 0)
        outcome[ids[ended]] = state.outcome[ended]
        declared[ids[ended]] = state.declared[ended]
        if ended.any():
            adjust[ids[ended]] = report_adjustment(params, tables, state, ended)
        running &= ~ended
        finished = ids.size - int(running.sum())
        if finished and 4 * finished >= ids.size:
            ids, state = ids[running], state.take(running)
            running = np.ones(ids.size, np.bool_)
    return bank_rows(tables, seeds, ret, length, outcome, sense, move, declared, leak, ret + adjust)


REPORT_REWARDS = ("realised", "expected")
"""What a report may earn a learner: the env's realised reward, or its expectation given the
readings (`report_adjustment`; `leak_env.sb3.LeakDetectionVecEnv`'s ``report_reward``, the SB3
configs' ``train_reward``)."""


def report_adjustment(
    params: ModelParams, tables: core.Tables, state: core.BatchState, ended: np.ndarray,
) -> np.ndarray:
    """Per env of ``ended`` (a (batch,) bool mask of finished envs): expected minus realised report reward.

    A report's reward is ``correct_report_reward`` (0) if the declared cell is the leak, else
    ``wrong_report_reward`` (-1000). Its expectation given every reading of the episode is
    ``P * correct + (1 - P) * wrong`` with ``P = P(L = declared | readings)`` under Mother
    Nature's own model (`leak_env.core.nature_belief`; not the DPN's, which may be wrong). The
    declared cell is a function of the readings and the tie-break stream, which are
    independent of the leak given the readings, so by the tower property the return plus this
    adjustment (the ``expected_return``) has the return's expectation and a smaller variance.
    An abort's reward is kept as it is (adjustment 0).
    """
    index = np.flatnonzero(ended)
    out = np.zeros(index.size)
    codes = state.outcome[index]
    reported = (codes == _CORRECT) | (codes == _WRONG)
    if reported.any():
        chosen = index[reported]
        belief = core.nature_belief(params.nature, tables, state, chosen)
        p = belief[np.arange(chosen.size), state.declared[chosen]]
        good, bad = params.correct_report_reward, params.wrong_report_reward
        realised = np.where(codes[reported] == _CORRECT, good, bad)
        out[reported] = (p * good + (1.0 - p) * bad) - realised
    return out


def bank_state(tables: core.Tables, seeds: Sequence[int], copies: int) -> core.BatchState:
    """``copies`` copies of the bank, reset: env ``p * len(seeds) + j`` plays episode ``j``."""
    state = core.BatchState.empty(copies * len(seeds), tables.rows, tables.cols)
    state.root_key[:] = np.tile([core.root_key(int(s)) for s in seeds], copies)
    core.reset(tables, state, np.ones(state.t.shape[0], np.bool_))
    return state


def bank_rows(
    tables: core.Tables, seeds: Sequence[int], ret: np.ndarray, length: np.ndarray,
    outcome: np.ndarray, sense: np.ndarray, move: np.ndarray, declared: np.ndarray, leak: np.ndarray,
    expected: np.ndarray,
) -> list[list[dict[str, Any]]]:
    """The `ROW_KEYS` rows of a `bank_state` batch's finished episodes, one list per copy.

    Args:
        tables: the env's tables (for the distances).
        seeds: the bank.
        ret: (copies * len(seeds),) undiscounted return per episode.
        length: actions per episode.
        outcome: outcome code per episode (`leak_env.core.OUTCOMES`).
        sense: sense actions per episode.
        move: move actions per episode.
        declared: declared cell per episode (-1: none).
        leak: leak cell per episode.
        expected: expected return given the readings per episode (`report_adjustment`).
    """
    n_seeds = len(seeds)
    out: list[list[dict[str, Any]]] = []
    for p in range(len(ret) // n_seeds if n_seeds else 0):
        rows = []
        for j, seed in enumerate(seeds):
            i = p * n_seeds + j
            rows.append({
                "test_episode": j,
                "episode_seed": int(seed),
                "return": float(ret[i]),
                "expected_return": float(expected[i]),
                "length": int(length[i]),
                "outcome": core.OUTCOMES[int(outcome[i])],
                "sense": int(sense[i]),
                "move": int(move[i]),
                "distance": None if declared[i] < 0 else int(tables.dist[declared[i], leak[i]]),
            })
        out.append(rows)
    return out

def bootstrap_ci(
    values: Sequence[float], rng: np.random.Generator, draws: int = 10_000, level: float = 0.95
) -> tuple[float, float]:
    """Percentile-bootstrap interval of the mean of ``values``, the project's one bootstrap.

    ``draws`` resamples of ``values`` (with replacement) from ``rng``, drawn in chunks of at
    most 4,000,000 numbers to bound memory; returns the (low, high) percentiles at ``level``.
    """
    values = np.asarray(values, dtype=np.float64)
    if values.size == 0:
        raise ValueError("bootstrap_ci needs at least one value")
    means = np.empty(draws)
    chunk = max(1, 4_000_000 // values.size)
    for lo in range(0, draws, chunk):
        hi = min(draws, lo + chunk)
        means[lo:hi] = values[rng.integers(0, values.size, size=(hi - lo, values.size))].mean(axis=1)
    low, high = np.percentile(means, [50 * (1 - level), 50 * (1 + level)])
    return float(low), float(high)
