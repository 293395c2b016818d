"""Tabular Q-learning over the discretised belief ``bins_k`` (thesis Sections 4.3, 6.2.1, eq. 25).

The table is sparse: it holds only the states where an action was chosen while learning; an
unseen state reads 0 for every action. A state, the observation ``(y, x, bin_0, ...,
bin_{N-1})``, is stored under its mixed-radix code (radices: the observation space's
``nvec``), in one compiled dict keyed by ``(lane, code)``, so the learning loop never leaves
compiled code (`_kernels.tabular_block_loop`). Codes are int64: the learner takes spaces of up
to 2**63 states (3x3 with 10 bins, the thesis's largest table, has 9 * 10**9). Tables 5 and 6
of the thesis give the bound ``N * k**N * 6`` on the entries (`leak_env.table_entries_bound`);
`TabularQ.size` reports the entries actually visited.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numba import types
from numba.typed import Dict

from thesis_agents import _kernels
from thesis_agents.config import AgentConfig
from thesis_agents.policy import N_ACTIONS, epsilon_greedy

Key = tuple[int, ...]

MAX_STATES = 2**63 - 1
"""The most distinct states (product of the observation's radices) a table can key."""


class TabularQ:
    """The tables of ``lanes`` independent Q-learners, updated together.

    The lanes' states live in one dict ``(lane, code) -> row`` and their q-values in one
    shared (rows, 6) store, so the lanes' updates run as one compiled call. Row 0 is never
    written: it is the all-zero value of an unseen state. Rows are numbered in the order the
    states were first met; the numbers do not affect any result.

    Args:
        lanes: number of independent learners.
        config: the hyper-parameters.
        representation: the ``bins_<k>`` name, carried into saved agents.
        nvec: the radices of an observation (`gymnasium.spaces.MultiDiscrete.nvec`:
            ``(rows, cols, k, ..., k)`` for ``bins_k``).
    """

    def __init__(self, lanes: int, config: AgentConfig, representation: str, nvec: Any) -> None:
        self.config, self.representation = config, representation
        self.nvec = np.asarray(nvec, np.int64).reshape(-1)
        if self.nvec.size == 0 or np.any(self.nvec < 1):
            raise ValueError(f"nvec must be positive radices; got {self.nvec.tolist()}")
        states = math.prod(int(n) for n in self.nvec)
        if states > MAX_STATES:
            raise ValueError(
                f"the tabular learner keys at most 2**63 - 1 states; {representation!r} has "
                f"{states:.3g} (radices {self.nvec.tolist()})"
            )
        self.index = Dict.empty(types.UniTuple(types.int64, 2), types.int64)
        self.values = np.zeros((1024, N_ACTIONS))  # (capacity, 6) rows of every lane's table
        self.used = np.ones(1, np.int64)  # rows in use, row 0 included
        self.entries_per_lane = np.zeros(lanes, np.int64)  # (lanes,) states stored per lane

    def codes(self, obs: np.ndarray) -> np.ndarray:
        """(n,) int64 codes of a (n, size) batch of observations (radices checked)."""
        obs = np.asarray(obs, np.int64)
        if obs.ndim != 2 or obs.shape[1] != self.nvec.size:
            raise ValueError(f"obs must have shape (n, {self.nvec.size}); got {obs.shape}")
        if np.any((obs < 0) | (obs >= self.nvec)):
            raise ValueError(f"obs entries must lie in [0, nvec) with nvec {self.nvec.tolist()}")
        return _kernels.mixed_radix(obs, self.nvec)

    def encode(self, obs: np.ndarray, insert: np.ndarray | None = None, lanes: np.ndarray | None = None) -> np.ndarray:
        """Table rows of a (n, size) batch of bins observations, row ``i`` of lane ``lanes[i]``.

        ``lanes`` defaults to ``0..n-1`` (one observation per lane). Observations in ``insert``
        (default: all) add their state to their lane's table when it is new; the others read
        row 0 for an unseen state.
        """
        codes = self.codes(obs)
        n = codes.shape[0]
        lanes = np.arange(n, dtype=np.int64) if lanes is None else np.asarray(lanes, np.int64)
        insert = np.ones(n, np.bool_) if insert is None else np.asarray(insert, np.bool_)
        self.reserve(n)
        rows = np.empty(n, np.int64)
        _kernels.table_rows(self.index, lanes, codes, insert, self.used, self.entries_per_lane, rows)
        return rows

    def reserve(self, n: int) -> None:
        """Make room in the store for ``n`` more rows."""
        while self.used[0] + n > self.values.shape[0]:
            self.values = np.concatenate([self.values, np.zeros_like(self.values)])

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
        return N_ACTIONS * self.entries_per_lane

    def lane_entries(self, lane: int) -> tuple[np.ndarray, np.ndarray]:
        """A lane's states as (states, size) observations and their (states,) rows, in the order met."""
        pairs = [(row, code) for (i, code), row in self.index.items() if i == lane]
        pairs.sort()
        rows = np.array([row for row, _ in pairs], np.int64)
        codes = np.array([code for _, code in pairs], np.int64)
        return _kernels.mixed_radix_decode(codes, self.nvec), rows

    def agent(self, lane: int, rng: np.random.Generator) -> TabularQAgent:
        """The predictor of one lane; it reads (does not copy) the lane's table."""
        return TabularQAgent(self, lane, rng)


class TabularQAgent:
    """A tabular Q learner's policy behind SB3's predictor protocol.

    Args:
        values: the tables (`TabularQ`) the agent reads; the agent is lane ``lane`` of them.
        lane: which learner.
        rng: source of the tie-breaks (and of exploration); default: a fresh, unseeded one.
    """

    def __init__(self, values: TabularQ, lane: int, rng: np.random.Generator | None = None) -> None:
        self.values, self.lane = values, int(lane)
        self.config, self.representation = values.config, values.representation
        self.rng = np.random.default_rng() if rng is None else rng

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        """(n, 6) q-values of a (n, size) batch of bins observations (0 for unseen states)."""
        obs = np.asarray(obs, np.int64)
        n = obs.shape[0]
        rows = self.values.encode(obs, np.zeros(n, np.bool_), np.full(n, self.lane, np.int64))
        return self.values.values[rows]

    def entries(self) -> dict[Key, np.ndarray]:
        """The table as ``state -> (6,) q-values``."""
        obs, rows = self.values.lane_entries(self.lane)
        return {tuple(o): self.values.values[r].copy() for o, r in zip(obs.tolist(), rows, strict=True)}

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
        """Write the visited states (in the order met), their q-values and the config to ``.npz``."""
        keys, rows = self.values.lane_entries(self.lane)
        meta = {
            "learner": "tabular", "config": self.config.to_dict(),
            "representation": self.representation, "nvec": self.values.nvec.tolist(),
        }
        np.savez(path, keys=keys, values=self.values.values[rows].reshape(-1, N_ACTIONS),
                 meta=np.array(json.dumps(meta)))

    @classmethod
    def load(cls, path: str | Path, rng: np.random.Generator | None = None) -> TabularQAgent:
        """Read an agent written by `save`."""
        with np.load(path) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("learner") != "tabular":
                raise ValueError(f"{path} holds a {meta.get('learner')!r} agent, not a tabular one")
            keys, values = data["keys"], data["values"]
        table = TabularQ(1, AgentConfig.from_dict(meta["config"]), meta["representation"], meta["nvec"])
        rows = table.encode(keys.reshape(-1, len(meta["nvec"])), lanes=np.zeros(len(keys), np.int64))
        table.values[rows] = values
        return cls(table, 0, rng)
