"""Tabular Q-learning over the discretised belief ``bins_k`` (thesis Sections 4.3, 6.2.1, eq. 25).

The table is sparse: a dict keyed by the observation tuple ``(y, x, bin_0, ..., bin_{N-1})``
holds only the states where an action was chosen while learning; an unseen state reads 0 for
every action. Tables 5 and 6 of the thesis give the bound ``N * k**N * 6`` on the entries
(`leak_env.table_entries_bound`); `TabularQ.size` reports the entries actually visited.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from thesis_agents import _kernels
from thesis_agents.config import AgentConfig
from thesis_agents.policy import N_ACTIONS, epsilon_greedy

Key = tuple[int, ...]


class TabularQ:
    """The tables of ``lanes`` independent Q-learners, updated together.

    Every lane has its own dict ``key -> row``; the rows live in one shared (rows, 6) store so
    that the lanes' TD updates run as one compiled call. Row 0 is never written: it is the
    all-zero value of an unseen state.

    Args:
        lanes: number of independent learners.
        config: the hyper-parameters.
        representation: the ``bins_<k>`` name, carried into saved agents.
    """

    def __init__(self, lanes: int, config: AgentConfig, representation: str) -> None:
        self.config, self.representation = config, representation
        self.tables: list[dict[Key, int]] = [{} for _ in range(lanes)]
        self.values = np.zeros((1024, N_ACTIONS))  # (capacity, 6) rows of every lane's table
        self.used = 1

    def encode(self, obs: np.ndarray, insert: np.ndarray | None = None) -> np.ndarray:
        """Table rows of a (lanes, size) batch of bins observations.

        Lanes in ``insert`` (default: all) add their state to their table when it is new; the
        others read row 0 for an unseen state.
        """
        rows = np.zeros(obs.shape[0], np.int64)
        for i, key in enumerate(map(tuple, obs.tolist())):
            table = self.tables[i]
            row = table.get(key)
            if row is None and (insert is None or insert[i]):
                row = table[key] = self._new_row()
            rows[i] = 0 if row is None else row
        return rows

    def _new_row(self) -> int:
        if self.used == self.values.shape[0]:
            self.values = np.concatenate([self.values, np.zeros_like(self.values)])
        self.used += 1
        return self.used - 1

    def q_values(self, rows: np.ndarray) -> np.ndarray:
        """(lanes, 6) q-values of the lanes' rows."""
        return self.values[rows]

    def td_update(
        self, rows: np.ndarray, actions: np.ndarray, rewards: np.ndarray, terminal: np.ndarray,
        rows_next: np.ndarray, learn: np.ndarray,
    ) -> None:
        """One Q-learning step (eq. 25) per lane in ``learn`` (see `_kernels.tabular_td`)."""
        _kernels.tabular_td(
            self.values, rows, actions, rewards, terminal, rows_next, learn, self.config.gamma,
            self.config.alpha,
        )

    def size(self) -> np.ndarray:
        """(lanes,) entries (states x 6 actions) stored in each lane's table."""
        return np.array([N_ACTIONS * len(t) for t in self.tables], np.int64)

    def agent(self, lane: int, rng: np.random.Generator) -> TabularQAgent:
        """The predictor of one lane; it reads (does not copy) the lane's table."""
        return TabularQAgent(self.tables[lane], self, self.config, self.representation, rng)


class _Store:
    """A table of its own for a loaded agent (same interface as `TabularQ`'s store)."""

    def __init__(self, values: np.ndarray) -> None:
        self.values = values


class TabularQAgent:
    """A tabular Q learner's policy behind SB3's predictor protocol.

    Args:
        table: ``key -> row`` of the agent's states.
        store: object whose ``values`` (rows, 6) hold the q-values, row 0 all zero.
        config: the hyper-parameters (``epsilon`` is used when ``deterministic=False``).
        representation: the ``bins_<k>`` name.
        rng: source of the tie-breaks (and of exploration); default: a fresh, unseeded one.
    """

    def __init__(
        self, table: dict[Key, int], store: Any, config: AgentConfig, representation: str,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.table, self.store, self.config, self.representation = table, store, config, representation
        self.rng = np.random.default_rng() if rng is None else rng

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """(n, 6) q-values of a (n, size) batch of bins observations (0 for unseen states)."""
        rows = [self.table.get(key, 0) for key in map(tuple, np.asarray(obs, np.int64).tolist())]
        return self.store.values[np.array(rows, np.int64)]

    def entries(self) -> dict[Key, np.ndarray]:
        """The table as ``state -> (6,) q-values``."""
        return {key: self.store.values[row].copy() for key, row in self.table.items()}

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's protocol: greedy (``deterministic``) or epsilon-greedy actions, random ties.

        A 1-d observation gives a scalar action, a (n, size) batch (n,) actions.
        """
        obs = np.asarray(observation)
        single = obs.ndim == 1
        batch = obs.reshape(1, -1) if single else obs
        epsilon = 0.0 if deterministic else self.config.epsilon
        actions = epsilon_greedy(self.q_values(batch), self.rng, epsilon)
        return (actions[0] if single else actions), state

    def save(self, path: str | Path) -> None:
        """Write the visited states, their q-values and the config to an ``.npz`` file."""
        keys = np.array(list(self.table), np.int64).reshape(len(self.table), -1)
        values = self.store.values[np.array(list(self.table.values()), np.int64)].reshape(-1, N_ACTIONS)
        meta = {"learner": "tabular", "config": self.config.to_dict(), "representation": self.representation}
        np.savez(path, keys=keys, values=values, meta=np.array(json.dumps(meta)))

    @classmethod
    def load(cls, path: str | Path, rng: np.random.Generator | None = None) -> TabularQAgent:
        """Read an agent written by `save`."""
        with np.load(path) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("learner") != "tabular":
                raise ValueError(f"{path} holds a {meta.get('learner')!r} agent, not a tabular one")
            keys, values = data["keys"], data["values"]
            store = _Store(np.concatenate([np.zeros((1, N_ACTIONS)), values]))
        table = {tuple(k): i + 1 for i, k in enumerate(keys.tolist())}
        return cls(table, store, AgentConfig.from_dict(meta["config"]), meta["representation"], rng)
