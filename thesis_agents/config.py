"""The two configs of a thesis run: the learner's hyper-parameters and the train/test protocol.

Both are frozen, validated and JSON-serialisable (`to_dict` / `from_dict`); the environment
(grid, scenario, representation, max_steps) is given separately as `LeakDetectionEnv` keyword
arguments, see `thesis_agents.runner.run_lanes`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from leak_env.evaluation import TEST_BANK_START

LEARNERS = ("linear", "tabular")
# Test episode j is an env reset with seed TEST_BANK_START + j. Learning streams are spawned
# children of SeedSequence(run_seed) (non-empty spawn key), so they never share a test
# seed's stream.




def _check_fraction(name: str, value: float, low_open: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{name} must be a number; got {value!r}")
    ok = (0.0 < value <= 1.0) if low_open else (0.0 <= value <= 1.0)
    if not ok:
        raise ValueError(f"{name} must lie in {'(0, 1]' if low_open else '[0, 1]'}; got {value!r}")
    return float(value)


def _check_count(name: str, value: int, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return value


@dataclass(frozen=True)
class AgentConfig:
    """Hyper-parameters of a thesis learner (thesis Section 7: epsilon 0.05, gamma 0.99, alpha 0.01)."""

    learner: str = "linear"
    """``linear`` (gradient-descent Q, eqs. 29, 30, 59) or ``tabular`` (Q-learning, eq. 25)."""
    epsilon: float = 0.05
    """Probability of a uniformly random action while learning (epsilon-greedy)."""
    gamma: float = 0.99
    """Discount factor; SPEC.md section 9: 0.99 makes never reporting optimal, 1 does not."""
    alpha: float = 0.01
    """Constant step size of the TD update."""
    learning_max_steps: int = 0
    """Beyond the thesis: if positive, a deadline of the learning phase only: learning episodes
    abort (terminal, with the env's abort penalty) after this many steps; test episodes keep the
    env's ``max_steps``. 0: learning episodes end at the env's ``max_steps`` (the thesis)."""
    double_q: bool = False
    """Beyond the thesis, linear learner only: double Q-learning (`thesis_agents.linear`)."""

    def __post_init__(self) -> None:
        if self.learner not in LEARNERS:
            raise ValueError(f"learner {self.learner!r} is unknown; choose one of {', '.join(LEARNERS)}")
        object.__setattr__(self, "epsilon", _check_fraction("epsilon", self.epsilon, low_open=False))
        object.__setattr__(self, "gamma", _check_fraction("gamma", self.gamma, low_open=False))
        object.__setattr__(self, "alpha", _check_fraction("alpha", self.alpha, low_open=True))
        _check_count("learning_max_steps", self.learning_max_steps, 0)
        if not isinstance(self.double_q, bool):
            raise ValueError(f"double_q must be a bool; got {self.double_q!r}")
        if self.double_q and self.learner != "linear":
            raise ValueError(f"double_q is for the linear learner only; got learner {self.learner!r}")

    def to_dict(self) -> dict[str, Any]:
        """The config as a JSON-ready dict."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AgentConfig:
        """Inverse of `to_dict`; unknown keys are an error."""
        return cls(**_known(cls, data))


UNLIMITED = 2**63 - 1
"""A block quota (of episodes or steps) that never binds."""


@dataclass(frozen=True)
class Protocol:
    """Alternating learning and test blocks (thesis Section 7; Sets A/B are the defaults)."""

    learning_episodes: int = 50_000
    """Learning episodes of a run (Set C: 100,000)."""
    test_every: int = 5_000
    """Learning episodes per block; a test block follows each (Set C: 10,000)."""
    test_episodes: int = 100
    """Greedy test episodes per test block: the bank's first ``test_episodes`` seeds."""
    test_bank_start: int = TEST_BANK_START
    """Seed of test episode 0 (see `TEST_BANK_START`)."""
    test_at_start: bool = False
    """Also test the initial (all-zero) values, as block 0."""
    learning_steps: int = 0
    """If positive, the budget is this many learning env steps per run instead of
    ``learning_episodes``: a block ends after exactly ``test_every_steps`` steps of a lane, in
    the middle of an episode if need be (for comparisons with learners budgeted in env steps)."""
    test_every_steps: int = 0
    """Learning env steps per block when ``learning_steps`` is set."""
    final_test_episodes: int = 0
    """If positive, after the last test block the trained agents also play a final bank of this
    many episodes (seeds from ``test_bank_start``, so it holds the block bank): rows with
    ``bank="final"``, which the ranking tables use. 0: no final bank."""

    def __post_init__(self) -> None:
        _check_count("learning_episodes", self.learning_episodes, 0)
        _check_count("test_every", self.test_every, 1)
        _check_count("test_episodes", self.test_episodes, 0)
        _check_count("test_bank_start", self.test_bank_start, 0)
        _check_count("learning_steps", self.learning_steps, 0)
        _check_count("test_every_steps", self.test_every_steps, 0)
        _check_count("final_test_episodes", self.final_test_episodes, 0)
        if self.learning_steps and self.test_every_steps < 1:
            raise ValueError(f"test_every_steps must be >= 1 with learning_steps; got {self.test_every_steps}")
        if not isinstance(self.test_at_start, bool):
            raise ValueError(f"test_at_start must be a bool; got {self.test_at_start!r}")

    @property
    def blocks(self) -> list[int]:
        """Learning episodes of each block; the last one is shorter if ``test_every`` does not divide."""
        full, rest = divmod(self.learning_episodes, self.test_every)
        return [self.test_every] * full + ([rest] if rest else [])

    @property
    def quotas(self) -> list[tuple[int, int]]:
        """Per block, (learning episodes, learning steps); the unbudgeted one is 2**63 - 1."""
        if not self.learning_steps:
            return [(episodes, UNLIMITED) for episodes in self.blocks]
        full, rest = divmod(self.learning_steps, self.test_every_steps)
        return [(UNLIMITED, steps) for steps in [self.test_every_steps] * full + ([rest] if rest else [])]

    def test_seeds(self) -> list[int]:
        """The seed bank of the test blocks, shared by every agent and run."""
        return [self.test_bank_start + j for j in range(self.test_episodes)]

    def final_seeds(self) -> list[int]:
        """The seed bank of the final test (empty without ``final_test_episodes``)."""
        return [self.test_bank_start + j for j in range(self.final_test_episodes)]

    def to_dict(self) -> dict[str, Any]:
        """The protocol as a JSON-ready dict."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Protocol:
        """Inverse of `to_dict`; unknown keys are an error."""
        return cls(**_known(cls, data))


def _known(cls: type, data: dict[str, Any]) -> dict[str, Any]:
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{cls.__name__} has no field(s) {unknown}; fields: {sorted(names)}")
    return dict(data)


SET_A = Protocol()
"""Sets A and B of the thesis: 50,000 learning episodes, 100 test episodes every 5,000."""
SET_C = Protocol(learning_episodes=100_000, test_every=10_000)
"""Set C: 100,000 learning episodes, 100 test episodes every 10,000 (with max_steps=2500)."""
