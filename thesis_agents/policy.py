"""Epsilon-greedy action selection with uniformly random tie-breaking (thesis Section 4.3).

"In case of ties, one of the actions that leads to the highest q-value is selected randomly":
with all values starting at 0, a first-index argmax would fly north into the border forever.
Every draw comes from an explicit `np.random.Generator`; each decision takes three uniforms
(explore?, random action, tie-break) whether or not it needs them, so a lane's stream advances
by a fixed amount per decision and batched lanes replay sequential runs exactly.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from thesis_agents import _kernels

N_ACTIONS = _kernels.N_ACTIONS

CHUNK = 1024
"""Decisions drawn at once per lane (a lane's stream does not depend on it being batched)."""


def epsilon_greedy(q: np.ndarray, rng: np.random.Generator, epsilon: float) -> np.ndarray:
    """Epsilon-greedy actions for a batch of q-values, ties broken uniformly at random.

    Args:
        q: (n, 6) q-values.
        rng: the source of every random choice (three uniforms per row).
        epsilon: probability of a uniformly random action (0: greedy).

    Returns:
        (n,) int64 actions.
    """
    q = np.ascontiguousarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != N_ACTIONS:
        raise ValueError(f"q must have shape (n, {N_ACTIONS}); got {q.shape}")
    n = q.shape[0]
    uniforms = rng.random((n, 1, 3))
    out = np.empty(n, np.int64)
    _kernels.select_actions(q, uniforms, np.zeros(n, np.int64), float(epsilon), np.ones(n, np.bool_), out)
    return out


class LaneUniforms:
    """Per-lane uniforms for `_kernels.select_actions`, drawn ``CHUNK`` decisions at a time.

    Args:
        rngs: one generator per lane.
    """

    def __init__(self, rngs: Sequence[np.random.Generator]) -> None:
        self.rngs = list(rngs)
        self.uniforms = np.stack([rng.random((CHUNK, 3)) for rng in self.rngs])  # (lanes, CHUNK, 3)
        self.cursor = np.zeros(len(self.rngs), np.int64)  # (lanes,) next unused decision

    def select(self, q: np.ndarray, epsilon: float, act: np.ndarray, out: np.ndarray) -> None:
        """Write epsilon-greedy actions of the lanes in ``act`` (a report elsewhere) into ``out``."""
        if _kernels.select_actions(q, self.uniforms, self.cursor, epsilon, act, out):
            self.refill()

    def refill(self) -> None:
        """Draw fresh uniforms for the lanes that used up theirs (after a selection said so)."""
        for i in np.flatnonzero(self.cursor >= CHUNK):
            self.uniforms[i] = self.rngs[i].random((CHUNK, 3))
            self.cursor[i] = 0
