"""Infotaxis on the leak belief, with a value-of-information stopping rule.

The next MEMS reading in cell ``c``, and the leak belief after it, follow from a
``belief_state`` observation alone, under the helicopter's own (DPN) model:

1. *Soft evidence without MEMS.* ``lam_c = logit z_c`` is the sum of the per-sensor
   log-likelihood ratios of Gas (eq. 44, uniform Gas prior), and the MEMS term depends only on
   cell ``c``'s MEMS counts ``(k_T, k_F)`` (`mems_llr`, the semantics of
   `leak_env.kernels.sensor_llr`). After ``k`` true readings out of ``m`` more,
   ``lam_c' = lam_c - mems_llr(k_T, k_F) + mems_llr(k_T + k, k_F + m - k)``; the other cells
   keep theirs, and the new belief is eqs. 45-49 (`leak_env.core.belief_batch`).
2. *Gas posterior.* Given ``L = l`` the cells are independent, so
   ``P(Gas_c = T | L = l, e_c) = q z / (q z + (1 - q)(1 - z)) = sigmoid(lam_c + logit q_lc)``
   and ``P(Gas_c = T | E) = sum_l P(L = l | E) sigmoid(lam_c + logit q_lc)``.
3. *MEMS latent.* The readings depend on Gas through a two-state component ``j`` (the MEMS
   latent of the causal model, Gas itself for the direct model), ``w_g = P(j = T | Gas = g)``.
   Cell ``c``'s other readings are independent of its MEMS latent given Gas, so
   ``P(j = T | g, E) = P(j = T | g, MEMS history of c) = sigmoid(logit w_g + delta)`` with
   ``delta = k_T log(a_T / a_F) + k_F log((1 - a_T) / (1 - a_F))``, ``a_j = P(S = T | j)``.
4. *Predictive.* With ``pi_c = sum_g P(Gas_c = g | E) P(j = T | g, E)``, the number ``k`` of
   true readings among ``m`` more is the mixture ``pi Bin(k; m, a_T) + (1 - pi) Bin(k; m, a_F)``;
   for ``m = 1``, ``P(r = T | E) = pi a_T + (1 - pi) a_F``. Under the correct model the
   expected new belief equals the current one (a martingale; the tests check it).

The fixed sensors also read every step, whatever the action; their counts are not in the
observation, so their expected information is ignored: the lookahead (and the stopping rule)
sees only MEMS readings, which makes the rule err towards reporting early.

Action choice (travel-cost-normalised infotaxis): the value of heading for cell ``c`` is the
expected entropy reduction of one MEMS reading there, per step spent (``d(pos, c) + 1``); the
helicopter senses if the best cell is its own, else moves one step along a Manhattan path. For
a neighbour this is "the value of sensing at the destination one step later", per step; looking
at every cell keeps the helicopter from stalling once its neighbourhood is sensed out.

Stopping rule (value of information): reporting now is correct with probability
``max_l P(L = l | E)``. A plan "go to ``c`` and sense ``m`` times" (``1 <= m <= horizon``) is
expected to raise that to ``E[max_l P(L = l | E, readings)]`` and costs ``d(pos, c) + m`` steps,
each worth ``step_cost`` in units of ``correct - wrong`` report reward (1/1000 by default). The
policy reports when no plan's gain exceeds its cost. ``horizon = 1`` with only the current cell
is the myopic "one more step" rule; it stops as soon as no single reading can flip the argmax
(the expected max of a martingale only rises when the argmax can change), hence the horizon.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.special import comb

from baselines.reference import REPORT, BeliefView, ReferencePolicy, step_toward
from leak_env import core
from leak_env.core import contamination_tables, distance_matrix, sensor_params
from leak_env.model import ModelParams, SensorModel

_CHUNK = 2_000_000  # belief evaluations x cells per kernel call: bounds the temporaries' memory


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def _logit(p: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.log(p) - np.log1p(-p)


def entropy_bits(belief: np.ndarray) -> np.ndarray:
    """Shannon entropy in bits of categorical distributions over the last axis (0 log 0 = 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(belief > 0.0, belief * np.log2(belief), 0.0)
    return -terms.sum(axis=-1)


class MemsModel(NamedTuple):
    """The DPN's MEMS sensor as two mixture components (see the module docstring, step 3)."""

    llr_params: np.ndarray  # (9,) the MEMS row of leak_env.core.sensor_params
    a: np.ndarray  # (2,) P(S=T | component T), P(S=T | component F)
    logit_w: np.ndarray  # (2,) logit P(component T | Gas=T), logit P(component T | Gas=F)

    @classmethod
    def of(cls, dpn: SensorModel) -> MemsModel:
        """The MEMS part of a DPN sensor model (causal: the latent; direct: Gas itself)."""
        w = np.array(dpn.latent if dpn.structure == "causal" else (1.0, 0.0))
        return cls(sensor_params(dpn)[2], np.array(dpn.mems), _logit(w))


def mems_llr(k_true: np.ndarray, k_false: np.ndarray, mems: MemsModel) -> np.ndarray:
    """``log P(MEMS readings | Gas=T) - log P(... | Gas=F)``, vectorised `kernels.sensor_llr`."""
    sp = mems.llr_params
    delta = np.asarray(k_true) * sp[0] + np.asarray(k_false) * sp[1]
    if sp[8] != 0.0:
        return delta
    return np.logaddexp(sp[4] + delta, sp[5]) - np.logaddexp(sp[6] + delta, sp[7])


class Lookahead(NamedTuple):
    """What more MEMS readings are expected to do, for a batch of n observations on N cells."""

    belief: np.ndarray  # (n, N) leak belief recomputed from lam in float64
    entropy: np.ndarray  # (n,) its entropy in bits
    p_true: np.ndarray  # (n, N) P(next MEMS reading in c is true | evidence)
    expected_entropy: np.ndarray  # (n, N) E[entropy after one MEMS reading in c]
    expected_max: np.ndarray  # (n, N, horizon) E[max belief after m = 1..horizon readings in c]


class BeliefLookahead:
    """The MEMS lookahead of the module docstring for one grid and model.

    Args:
        rows, cols: the grid.
        params: the env's model numbers; the DPN's sensor model is the one used.
        horizon: largest number ``m`` of readings looked ahead in one cell.
    """

    def __init__(self, rows: int, cols: int, params: ModelParams, horizon: int) -> None:
        self.cells = rows * cols
        self.mems = MemsModel.of(params.dpn)
        self.q, self.log_q, self.log_1mq = contamination_tables(params.p, params.rho, rows + cols - 1)
        self.dist = distance_matrix(rows, cols)
        self.logit_q = (self.log_q - self.log_1mq)[self.dist]  # (leak l, cell c)
        # Outcomes of each plan length m: k = 0..m true readings, flattened.
        self.m = np.concatenate([np.full(m + 1, m) for m in range(1, horizon + 1)])
        self.k = np.concatenate([np.arange(m + 1) for m in range(1, horizon + 1)])
        self.horizon = horizon

    def belief(self, lam: np.ndarray) -> np.ndarray:
        """Eqs. 45-49 for (..., N) logits; an impossible row (direct model) comes back as NaN."""
        flat = np.ascontiguousarray(lam.reshape(-1, self.cells))
        out, ok = core.belief_batch(flat, self.q, self.log_q, self.log_1mq, self.dist)
        out[~ok] = np.nan
        return out.reshape(lam.shape)

    def component_posterior(self, view: BeliefView, belief: np.ndarray) -> np.ndarray:
        """``pi_c = P(MEMS component T in c | evidence)``, (n, N) (module docstring, steps 2-3)."""
        with np.errstate(invalid="ignore"):
            gas_given_leak = _sigmoid(view.lam[:, None, :] + self.logit_q[None])  # (n, l, c)
        gas = np.einsum("nl,nlc->nc", belief, np.nan_to_num(gas_given_leak))
        sp = self.mems.llr_params
        delta = view.mems_true * sp[0] + view.mems_false * sp[1]
        comp_t = _sigmoid(self.mems.logit_w[0] + delta)
        comp_f = _sigmoid(self.mems.logit_w[1] + delta)
        return gas * comp_t + (1.0 - gas) * comp_f

    def outcome_probabilities(self, pi: np.ndarray) -> np.ndarray:
        """``P(k true of m more readings in c)`` for every outcome (m, k): (n, N, outcomes)."""
        a_t, a_f = self.mems.a
        m, k = self.m, self.k
        choose = comb(m, k)
        like_t = choose * a_t**k * (1.0 - a_t) ** (m - k)
        like_f = choose * a_f**k * (1.0 - a_f) ** (m - k)
        return pi[..., None] * like_t + (1.0 - pi[..., None]) * like_f

    def __call__(self, view: BeliefView) -> Lookahead:
        """The lookahead of a batch of observations."""
        n, cells, outcomes = view.lam.shape[0], self.cells, self.m.size
        belief = self.belief(view.lam)
        prob = self.outcome_probabilities(self.component_posterior(view, belief))
        old = mems_llr(view.mems_true, view.mems_false, self.mems)  # (n, N)
        new = mems_llr(view.mems_true[..., None] + self.k, view.mems_false[..., None] + self.m - self.k,
                       self.mems)  # (n, N, outcomes)
        top = np.empty((n, cells, outcomes))
        ent = np.empty((n, cells, outcomes))
        step = max(1, _CHUNK // (cells * outcomes * cells))
        idx = np.arange(cells)
        for lo in range(0, n, step):
            hi = min(n, lo + step)
            # lam after outcome o of the plan in target cell c, laid out (rows, o, c, cells):
            # a copy of lam where only cell c's entry changes.
            lam = np.broadcast_to(view.lam[lo:hi, None, None, :], (hi - lo, outcomes, cells, cells)).copy()
            shifted = (view.lam[lo:hi] - old[lo:hi])[..., None] + new[lo:hi]  # (rows, c, o)
            lam[:, :, idx, idx] = shifted.transpose(0, 2, 1)
            after = self.belief(lam)
            after = np.where(np.isnan(after), belief[lo:hi, None, None, :], after)
            top[lo:hi] = after.max(axis=-1).transpose(0, 2, 1)
            ent[lo:hi] = entropy_bits(after).transpose(0, 2, 1)
        weighted_top = prob * top
        expected_max = np.stack(
            [weighted_top[..., self.m == m].sum(axis=-1) for m in range(1, self.horizon + 1)], axis=-1
        )
        first = self.m == 1
        return Lookahead(
            belief, entropy_bits(belief), prob[..., first][..., 1],
            (prob[..., first] * ent[..., first]).sum(axis=-1), expected_max,
        )


@dataclass(frozen=True)
class InfotaxisConfig:
    """Infotaxis with the value-of-information stopping rule (module docstring)."""

    # Tuned: `python -m baselines.reference_eval tune --bank 1000 --policies infotaxis`: with the
    # env's own cost (1/1000) horizon 3 gave -624.3 (3x3) / -762.0 (5x5), horizon 4 -623.4 / -761.2
    # (a tie, at 14 belief evaluations per cell instead of 9), horizon 1 (myopic) -655.1 / -796.5;
    # cost 1/2000 tied (-613.3 / -773.8), 1/4000 was worse. Record in baselines.reference_eval.
    horizon: int = 3
    """Largest number of readings in one cell a stopping-rule plan looks ahead (1: myopic)."""
    step_cost: float | None = None
    """Cost of a step in units of (correct - wrong) report reward; None: from the env's rewards
    (``|step_reward| / (correct_report_reward - wrong_report_reward)`` = 1/1000)."""

    def __post_init__(self) -> None:
        if isinstance(self.horizon, bool) or not isinstance(self.horizon, int) or self.horizon < 1:
            raise ValueError(f"horizon must be an integer >= 1; got {self.horizon!r}")
        if self.step_cost is not None and not (isinstance(self.step_cost, (int, float)) and self.step_cost >= 0):
            raise ValueError(f"step_cost must be None or a number >= 0; got {self.step_cost!r}")


class Infotaxis(ReferencePolicy):
    """Head for the most informative MEMS reading per step; report when more is not worth it.

    Args:
        rows, cols, params: see `ReferencePolicy`.
        config: horizon and step cost (`InfotaxisConfig`).
    """

    name = "infotaxis"

    def __init__(self, rows: int, cols: int, params: ModelParams | None = None,
                 config: InfotaxisConfig | None = None) -> None:
        super().__init__(rows, cols, params)
        self.config = InfotaxisConfig() if config is None else config
        self.lookahead = BeliefLookahead(rows, cols, self.params, self.config.horizon)
        cost = self.config.step_cost
        if cost is None:
            spread = self.params.correct_report_reward - self.params.wrong_report_reward
            if spread <= 0:
                raise ValueError("a correct report must pay more than a wrong one to derive step_cost")
            cost = abs(self.params.step_reward) / spread
        self.step_cost = float(cost)

    def act(self, view: BeliefView) -> np.ndarray:
        """See `ReferencePolicy.act`."""
        look = self.lookahead(view)
        steps = self.dist[view.pos]  # (n, N) distance from the helicopter to every cell
        m = np.arange(1, self.config.horizon + 1)
        gain = look.expected_max - look.belief.max(axis=1)[:, None, None]
        net = gain - self.step_cost * (steps[..., None] + m)
        report = net.reshape(net.shape[0], -1).max(axis=1) <= 0.0
        rate = (look.entropy[:, None] - look.expected_entropy) / (steps + 1.0)
        target = np.argmax(rate, axis=1)
        return np.where(report, REPORT, step_toward(view.pos, target, self.cols)).astype(np.int64)
