"""Linear Q with gradient descent (thesis Section 6.2.2, eqs. 29, 30, 59).

One weight vector per action, ``Q(B, a) = theta_a . phi(B)`` with ``phi`` the chosen continuous
representation (so 6 x 18 = 108 weights for ``ego_0``); the gradient of ``Q(B, a)`` with respect
to ``theta_a`` is ``phi(B)`` (eq. 59), so a TD step moves the taken action's weights only.
Weights start at 0. ``AgentConfig.double_q`` (beyond the thesis) learns two weight sets by
double Q-learning and acts on their mean (`_kernels.linear_double_td`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from thesis_agents import _kernels
from thesis_agents.config import AgentConfig
from thesis_agents.policy import N_ACTIONS, epsilon_greedy


class LinearQ:
    """The weights of ``lanes`` independent linear learners, updated together.

    Args:
        n_features: size of the representation.
        lanes: number of independent learners.
        config: the hyper-parameters.
        representation: the representation's name, carried into saved agents.
    """

    def __init__(self, n_features: int, lanes: int, config: AgentConfig, representation: str) -> None:
        self.config, self.representation = config, representation
        self.weights = np.zeros((lanes, N_ACTIONS, n_features))  # (lanes, 6, F) theta per action
        # Double Q-learning's two weight sets (2, lanes, 6, F), ``weights`` their mean; (0, ...) without
        self.halves = np.zeros((2 if config.double_q else 0, lanes, N_ACTIONS, n_features))
        self.updates = np.zeros(lanes, np.int64)  # (lanes,) TD updates so far (double Q's alternation)

    def encode(self, obs: np.ndarray, insert: np.ndarray | None = None) -> np.ndarray:
        """Features ``phi(B)`` of a (lanes, F) batch of observations, as float64."""
        return np.ascontiguousarray(obs, dtype=np.float64)

    def q_values(self, x: np.ndarray) -> np.ndarray:
        """(lanes, 6) q-values of the lanes' features ``x``."""
        return _kernels.linear_q(self.weights, x)

    def td_update(
        self, x: np.ndarray, actions: np.ndarray, rewards: np.ndarray, terminal: np.ndarray,
        x_next: np.ndarray, learn: np.ndarray,
    ) -> None:
        """One semi-gradient TD step per lane in ``learn`` (see `_kernels.linear_td`)."""
        _kernels.linear_td(self.arrays(), x, actions, rewards, terminal, x_next, learn)

    def arrays(self) -> _kernels.LinearValues:
        """The weights (shared, not copied) and step sizes as the compiled loops take them."""
        return _kernels.LinearValues(self.weights, self.halves, self.updates, self.config.gamma, self.config.alpha)

    def size(self) -> np.ndarray:
        """(lanes,) Euclidean norm of each lane's weights (the learning rows' ``weight_norm``)."""
        return np.sqrt((self.weights**2).sum(axis=(1, 2)))

    def agent(self, lane: int, rng: np.random.Generator) -> LinearQAgent:
        """The predictor of one lane; it shares (does not copy) the lane's weights."""
        return LinearQAgent(self.weights[lane], self.config, self.representation, rng)


class LinearQAgent:
    """A linear Q learner's policy behind SB3's predictor protocol.

    Args:
        weights: (6, F) one weight vector per action.
        config: the hyper-parameters (``epsilon`` is used when ``deterministic=False``).
        representation: the name of the representation the weights read.
        rng: source of the tie-breaks (and of exploration); default: a fresh, unseeded one.
    """

    def __init__(
        self, weights: np.ndarray, config: AgentConfig, representation: str,
        rng: np.random.Generator | None = None,
    ) -> None:
        if weights.ndim != 2 or weights.shape[0] != N_ACTIONS:
            raise ValueError(f"weights must have shape ({N_ACTIONS}, features); got {weights.shape}")
        self.weights, self.config, self.representation = weights, config, representation
        self.rng = np.random.default_rng() if rng is None else rng

    @property
    def n_features(self) -> int:
        """Length of the observations the agent reads."""
        return self.weights.shape[1]

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """(n, 6) q-values of a (n, F) batch of observations."""
        x = np.ascontiguousarray(obs, dtype=np.float64)
        return _kernels.linear_q(np.broadcast_to(self.weights, (x.shape[0], *self.weights.shape)), x)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's protocol: greedy (``deterministic``) or epsilon-greedy actions, random ties.

        A (F,) observation gives a scalar action, a (n, F) batch (n,) actions.
        """
        obs = np.asarray(observation)
        single = obs.ndim == 1
        batch = obs.reshape(1, -1) if single else obs
        if batch.ndim != 2 or batch.shape[1] != self.n_features:
            raise ValueError(f"observation must have shape ({self.n_features},) or (n, {self.n_features})")
        epsilon = 0.0 if deterministic else self.config.epsilon
        actions = epsilon_greedy(self.q_values(batch), self.rng, epsilon)
        return (actions[0] if single else actions), state

    def save(self, path: str | Path) -> None:
        """Write the weights and the config to an ``.npz`` file."""
        meta = {"learner": "linear", "config": self.config.to_dict(), "representation": self.representation}
        np.savez(path, weights=self.weights, meta=np.array(json.dumps(meta)))

    @classmethod
    def load(cls, path: str | Path, rng: np.random.Generator | None = None) -> LinearQAgent:
        """Read an agent written by `save`."""
        with np.load(path) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("learner") != "linear":
                raise ValueError(f"{path} holds a {meta.get('learner')!r} agent, not a linear one")
            weights = data["weights"].copy()
        return cls(weights, AgentConfig.from_dict(meta["config"]), meta["representation"], rng)
