"""Non-learning reference policies on the ``belief_state`` representation.

Every policy is an SB3-style predictor (``predict(obs, state, episode_start, deterministic)``)
on a batch of ``belief_state`` observations, so `leak_env.evaluation.evaluate` runs them with
``representation="belief_state"``. They are *stateless*: each action is a function of the
observation alone (plus, for `RandomPolicy`, its own random stream). The observation holds no
step count, so "wait k steps" is "sense in place k times" (the MEMS counts count senses) and
"stops improving" is "the argmax cell's MEMS evidence is saturated" (see `SeekAndSense`).

Tuned defaults come from ``python -m baselines.reference_eval tune`` on the tuning bank
(seeds ``TUNING_BANK_START + i``), disjoint from the shared test bank (`leak_env.evaluation.TEST_BANK_START`); see
`baselines.reference_eval`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from leak_env.actions import EAST, NORTH, REPORT, SENSE, SOUTH, WEST
from leak_env.core import check_grid, distance_matrix, nearest_argmax
from leak_env.model import ModelParams


class BeliefView(NamedTuple):
    """A batch of ``belief_state`` observations, split into its five blocks (n envs, N cells)."""

    pos: np.ndarray  # (n,) int64 flat cell of the helicopter
    belief: np.ndarray  # (n, N) float64 leak belief P(L = c | evidence)
    lam: np.ndarray  # (n, N) float64 logit of the soft evidence z_c
    mems_true: np.ndarray  # (n, N) int64 MEMS true readings per cell
    mems_false: np.ndarray  # (n, N) int64 MEMS false readings per cell


def parse_belief_state(obs: np.ndarray, cells: int) -> BeliefView:
    """Split a (n, 5N) batch of ``belief_state`` observations (see `BeliefView`)."""
    obs = np.asarray(obs, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[1] != 5 * cells:
        raise ValueError(
            f"reference policies read the 'belief_state' representation: (n, {5 * cells}) "
            f"observations for {cells} cells; got shape {obs.shape}"
        )
    blocks = [obs[:, i * cells : (i + 1) * cells] for i in range(5)]
    counts = [np.rint(b).astype(np.int64) for b in blocks[3:]]
    return BeliefView(np.argmax(blocks[0], axis=1), blocks[1], blocks[2], *counts)


def step_toward(pos: np.ndarray, target: np.ndarray, cols: int) -> np.ndarray:
    """The first move of a Manhattan path from ``pos`` to ``target`` (flat cells, (n,) each).

    Moves along the axis with the larger remaining distance first (rows on a tie), which keeps
    the path near the diagonal. Where ``pos == target`` the answer is `SENSE`.
    """
    (y, x), (ty, tx) = np.divmod(pos, cols), np.divmod(target, cols)
    dy, dx = ty - y, tx - x
    vertical = np.abs(dy) >= np.abs(dx)
    act = np.where(vertical, np.where(dy < 0, NORTH, SOUTH), np.where(dx > 0, EAST, WEST))
    return np.where((dy == 0) & (dx == 0), SENSE, act).astype(np.int64)


class ReferencePolicy:
    """Base of the reference policies: the SB3 predictor protocol over `BeliefView` batches.

    Args:
        rows, cols: the grid.
        params: the env's model numbers (default: `ModelParams()`, corr_corr).
    """

    name = "reference"

    def __init__(self, rows: int, cols: int, params: ModelParams | None = None) -> None:
        check_grid(rows, cols)
        self.rows, self.cols, self.cells = rows, cols, rows * cols
        self.params = ModelParams() if params is None else params
        self.dist = distance_matrix(rows, cols)

    def act(self, view: BeliefView) -> np.ndarray:
        """The (n,) int64 actions of a batch of observations."""
        raise NotImplementedError

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3's protocol: actions for a (n, 5N) batch (or one (5N,) observation); ``state`` is passed through."""
        obs = np.asarray(observation)
        single = obs.ndim == 1
        actions = self.act(parse_belief_state(obs.reshape(1, -1) if single else obs, self.cells))
        return (actions[0] if single else actions), state


def check_int(name: str, value: int, minimum: int, maximum: int | None = None, why: str = "") -> None:
    """A ValueError naming ``name`` unless ``value`` is an integer in ``minimum..maximum`` (``why``: appended)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum or (
            maximum is not None and value > maximum):
        allowed = f">= {minimum}" if maximum is None else f"in {minimum}..{maximum}"
        raise ValueError(f"{name} must be an integer {allowed}{why}; got {value!r}")


def _check_threshold(value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
        raise ValueError(f"threshold must be a number in [0, 1]; got {value!r}")


class RandomPolicy(ReferencePolicy):
    """Uniform over the six actions, from its own generator (``deterministic`` is ignored).

    Args:
        rows, cols, params: see `ReferencePolicy`.
        seed: seed of the policy's own ``np.random.Generator``.
    """

    name = "random"

    def __init__(self, rows: int, cols: int, params: ModelParams | None = None, seed: int = 0) -> None:
        super().__init__(rows, cols, params)
        self.rng = np.random.default_rng(seed)

    def act(self, view: BeliefView) -> np.ndarray:
        """See `ReferencePolicy.act`."""
        return self.rng.integers(0, 6, size=view.pos.shape[0])


class ReportAtOnce(ReferencePolicy):
    """Report at t=0: the uniform belief's argmax is a uniformly random cell, ``-1000 (1 - 1/N)``."""

    name = "report_at_once"

    def act(self, view: BeliefView) -> np.ndarray:
        """See `ReferencePolicy.act`."""
        return np.full(view.pos.shape[0], REPORT, np.int64)


@dataclass(frozen=True)
class WaitConfig:
    """Wait ``senses`` steps, sensing in place, then report."""

    # Tuned: `python -m baselines.reference_eval tune --bank 1000 --policies wait` (3x3 and 5x5
    # corr_corr jointly, tuning seeds 2_000_000+i): senses=10 gave -683.0 / -829.0, senses=20
    # -674.0 / -839.0 (a tie); record in baselines.reference_eval's docstring.
    senses: int = 10
    """Sense actions before the report (0: report at once)."""

    def __post_init__(self) -> None:
        check_int("senses", self.senses, 0)


class WaitThenReport(ReferencePolicy):
    """Sense in place ``config.senses`` times, then report.

    There is no no-op action and the observation holds no step count, so waiting is sensing in
    the start corner and the MEMS counts (whose total is the number of senses) are the clock.
    """

    name = "wait"

    def __init__(self, rows: int, cols: int, params: ModelParams | None = None,
                 config: WaitConfig | None = None) -> None:
        super().__init__(rows, cols, params)
        self.config = WaitConfig() if config is None else config

    def act(self, view: BeliefView) -> np.ndarray:
        """See `ReferencePolicy.act`."""
        senses = (view.mems_true + view.mems_false).sum(axis=1)
        return np.where(senses < self.config.senses, SENSE, REPORT).astype(np.int64)


@dataclass(frozen=True)
class SeekConfig:
    """Seek-and-sense: report at ``threshold`` or when the argmax cell has ``patience`` MEMS readings."""

    # Tuned: `python -m baselines.reference_eval tune --bank 1000 --policies seek`: threshold=0.6,
    # patience=6 gave -619.8 (3x3) / -780.7 (5x5); thresholds 0.4-1.0 are within a point (the
    # belief rarely gets that high); patience 8 and 4 averaged -702.5 and -704.7 against -700.2
    # (ties within the noise). Record in reference_eval.
    threshold: float = 0.6
    """Report once the largest leak belief reaches this."""
    patience: int = 6
    """MEMS readings in the argmax cell after which sensing it again is deemed not to improve."""

    def __post_init__(self) -> None:
        _check_threshold(self.threshold)
        check_int("patience", self.patience, 1)


class SeekAndSense(ReferencePolicy):
    """Fly to the belief's argmax (Manhattan path), sense there, report when done.

    Report when the largest belief reaches ``threshold``, or when the argmax cell has had
    ``patience`` MEMS readings: its MEMS latent is then all but known (each reading is a 9:1
    likelihood ratio), so sensing it again stops improving the belief. This is the stateless form
    of "report when the max belief stops improving": the observation has no step count and no
    history, but the MEMS counts measure how much sensing the argmax cell has had. If sensing
    moves the argmax elsewhere, the policy flies there. While it senses, the fixed sensors keep
    reading, so ``patience`` also sets how long the policy waits for them.
    """

    name = "seek"

    def __init__(self, rows: int, cols: int, params: ModelParams | None = None,
                 config: SeekConfig | None = None) -> None:
        super().__init__(rows, cols, params)
        self.config = SeekConfig() if config is None else config

    def act(self, view: BeliefView) -> np.ndarray:
        """See `ReferencePolicy.act`."""
        target = nearest_argmax(view.belief, view.pos, self.dist)
        rows = np.arange(target.size)
        readings = view.mems_true[rows, target] + view.mems_false[rows, target]
        done = (view.belief.max(axis=1) >= self.config.threshold) | (readings >= self.config.patience)
        return np.where(done, REPORT, step_toward(view.pos, target, self.cols)).astype(np.int64)


@dataclass(frozen=True)
class CentreConfig:
    """Centre-then-sense: report at ``threshold`` or after ``budget`` MEMS readings at the centre."""

    # Tuned: `python -m baselines.reference_eval tune --bank 1000 --policies centre`: threshold=0.4,
    # budget=12 gave -657.1 (3x3) / -838.0 (5x5), budget=8 -663.5 / -833.0. Record in reference_eval.
    threshold: float = 0.4
    """Report once the largest leak belief reaches this."""
    budget: int = 12
    """Sense actions at the centre before reporting anyway."""

    def __post_init__(self) -> None:
        _check_threshold(self.threshold)
        check_int("budget", self.budget, 0)


class CentreThenSense(ReferencePolicy):
    """Fly to the grid's centre, sense there; report at the threshold or when the budget is spent.

    On an even side the centre is the central cell nearest to the helicopter (its start corner
    decides, and the choice is stable once it is there). The threshold is checked from the first
    step, on the way too: the fixed sensors inform the belief every step.
    """

    name = "centre"

    def __init__(self, rows: int, cols: int, params: ModelParams | None = None,
                 config: CentreConfig | None = None) -> None:
        super().__init__(rows, cols, params)
        self.config = CentreConfig() if config is None else config
        ys = sorted({(rows - 1) // 2, rows // 2})
        xs = sorted({(cols - 1) // 2, cols // 2})
        self.centres = np.array([y * cols + x for y in ys for x in xs])

    def act(self, view: BeliefView) -> np.ndarray:
        """See `ReferencePolicy.act`."""
        target = self.centres[np.argmin(self.dist[view.pos][:, self.centres], axis=1)]
        rows = np.arange(target.size)
        readings = view.mems_true[rows, target] + view.mems_false[rows, target]
        done = (view.belief.max(axis=1) >= self.config.threshold) | (readings >= self.config.budget)
        return np.where(done, REPORT, step_toward(view.pos, target, self.cols)).astype(np.int64)
