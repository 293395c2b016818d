"""`LeakDetectionEnv`: the thesis's leak-detection POMDP as a Gymnasium env (batch of one)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
from typing import Any, NamedTuple

import gymnasium as gym
import numba as nb
import numpy as np

from leak_env import core, kernels
from leak_env.actions import ACTION_NAMES, N_ACTIONS
from leak_env.model import NATURE, READINGS_PER_STEP, SENSORS, ModelParams, resolve_scenario
from leak_env.observations import features_rows, unpack
from leak_env.render import render_ansi, render_rgb
from leak_env.representations import Representation, make_representation

__all__ = ["ACTION_NAMES", "ENV_ARGS", "INFO_MODES", "N_ACTIONS", "LeakDetectionEnv", "EnvSetup", "setup_env",
           "with_deadline"]

INFO_MODES = ("full", "lean")
"""``info="full"``: every step's info (`batch_info`); ``"lean"``: only what learners read, the
episode's end (``outcome``, ``declared``, ``leak``; `end_info`)."""

STRUCTURE_DEFAULTS: dict[str, Any] = {
    "rows": 5, "cols": 5, "scenario": "corr_corr", "representation": "ego_2", "nature": None, "info": "full",
    "time_horizon": None,
}
"""The env arguments that are not model numbers, with their defaults."""
MODEL_ARGS = tuple(f.name for f in fields(ModelParams) if f.name not in ("dpn", "nature"))
"""The env arguments that are `ModelParams` fields (defaults: the dataclass's own)."""
ENV_ARGS = tuple(STRUCTURE_DEFAULTS) + MODEL_ARGS
"""Every argument the envs (single, vector, SB3 VecEnv) take besides their own (num_envs, ...)."""


class EnvSetup(NamedTuple):
    """What an env builds from its arguments: the one place they are read (`setup_env`)."""

    rows: int
    cols: int
    params: ModelParams
    tables: core.Tables
    representation: Representation
    info: str


def setup_env(owner: str, kwargs: Mapping[str, Any]) -> EnvSetup:
    """Validate the env arguments ``kwargs`` (`ENV_ARGS`) of class ``owner``; build what they fix."""
    unknown = sorted(set(kwargs) - set(ENV_ARGS))
    if unknown:
        raise TypeError(f"{owner} got unknown arguments {unknown}; it takes {', '.join(ENV_ARGS)}")
    args = {**STRUCTURE_DEFAULTS, **kwargs}
    rows, cols = args["rows"], args["cols"]
    core.check_grid(rows, cols)
    if args["info"] not in INFO_MODES:
        raise ValueError(f"info {args['info']!r} is unknown; choose 'full' or 'lean'")
    horizon = args["time_horizon"]
    if horizon is not None and (isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1):
        raise ValueError(f"time_horizon must be None (max_steps) or an integer >= 1; got {horizon!r}")
    params = ModelParams(
        dpn=resolve_scenario(args["scenario"]), nature=NATURE if args["nature"] is None else args["nature"],
        **{k: kwargs[k] for k in MODEL_ARGS if k in kwargs},
    )
    if horizon is not None and horizon < params.max_steps:
        raise ValueError(f"time_horizon must be None or at least max_steps ({params.max_steps}); got {horizon}: the "
                         "'+t' and '+argmax' features, log2(1 + n) / log2(1 + time_horizon) of at most max_steps "
                         "actions, stay within [0, 1]")
    return EnvSetup(
        int(rows), int(cols), params, core.make_tables(params, rows, cols),
        make_representation(args["representation"], rows, cols, horizon or params.max_steps), args["info"],
    )


def with_deadline(env_kwargs: Mapping[str, Any], max_steps: int) -> dict[str, Any]:
    """``env_kwargs`` for learning episodes cut at ``max_steps``, the ``+t`` feature's scale kept.

    A learner whose learning episodes end earlier than its test episodes (SB3's
    ``train_max_steps``, the thesis learners' ``learning_max_steps``) must read the same
    evidence feature at the same ``t`` in both: its ``time_horizon`` stays the test episodes'.
    """
    horizon = env_kwargs.get("time_horizon") or env_kwargs.get("max_steps", ModelParams.max_steps)
    return {**env_kwargs, "max_steps": max_steps, "time_horizon": horizon}


def batch_info(tables: core.Tables, state: core.BatchState) -> dict[str, Any]:
    """The per-step info of every env of a batch, as fresh arrays with a leading batch axis."""
    rows, cols = tables.rows, tables.cols
    batch = state.t.shape[0]
    counts = state.counts.reshape(batch, 3, 2, rows, cols).copy()
    info = {
        "leak_belief": state.belief.reshape(batch, rows, cols).copy(),
        "soft_evidence": core.state_soft_evidence(state).reshape(batch, rows, cols),
        "reading_counts": {s: counts[:, i] for i, s in enumerate(SENSORS)},
        "position": state.pos.copy(),
        "t": state.t.copy(),
    }
    if tables.latents_per_step:
        info["reading_histograms"] = reading_histograms(tables, state)
    return info


def reading_histograms(tables: core.Tables, state: core.BatchState) -> dict[str, np.ndarray]:
    """Reading B's sufficient statistics, fresh arrays: sensor -> int (batch, n + 1, rows, cols).

    ``[b, k]``: the steps of env ``b`` in which that sensor of a cell gave ``k`` true readings
    (Ion k = 0..5, Cond 0..3, MEMS 0..1: one reading per sense).
    """
    hist = state.hist.reshape(state.t.shape[0], 3, -1, tables.rows, tables.cols)
    return {s: hist[:, i, : n + 1].copy() for i, (s, n) in enumerate(zip(SENSORS, READINGS_PER_STEP, strict=True))}


def end_info(tables: core.Tables, state: core.BatchState, index: int) -> dict[str, Any]:
    """The extra info at the end of episode ``index`` of the batch: outcome, declared, leak."""
    cols = tables.cols
    declared = int(state.declared[index])
    return {
        "outcome": core.OUTCOMES[int(state.outcome[index])],
        "declared": None if declared < 0 else divmod(declared, cols),
        "leak": divmod(int(state.leak[index]), cols),
    }


def check_action(action: Any, name: str = "action") -> int:
    """Return ``action`` as an int in 0..5, else raise ValueError."""
    if type(action) is int or type(action) is np.int64:  # the common cases, without np.asarray
        value: Any = action
    else:
        value = np.asarray(action)
        if value.shape != () or not np.issubdtype(value.dtype, np.integer):
            raise ValueError(f"{name} must be an integer in 0..5; got {action!r}")
    if not 0 <= int(value) < N_ACTIONS:
        raise ValueError(f"{name} must be an integer in 0..5 (N, S, E, W, sense, report); got {action!r}")
    return int(value)


class LeakDetectionEnv(gym.Env):
    """A helicopter on a grid must find one chemical leak (thesis Chapter 6, SPEC.md).

    ## Description
    A leak sits in one cell of an ``rows`` x ``cols`` grid. Gas spreads around it
    (``P(Gas_c) = p * rho ** d_M(c, leak)``, eq. 42) and every cell hides one latent state
    per sensor type (Ion, Cond, MEMS; Table 1), fixed for the episode. Every step that is not a
    report, the fixed sensors of every cell give 5 Ion and 3 Cond readings; a sense action adds
    one MEMS reading in the helicopter's cell. Each cell's DPN turns its readings into soft
    evidence ``z_c = P(Gas_c | readings)`` under the scenario's sensor model, and the helicopter
    keeps the exact leak belief ``P(L | z)`` (eqs. 45-49), recomputed from all evidence.

    ## Action Space
    ``Discrete(6)``:

    | Num | Action | Effect |
    |-----|--------|--------|
    | 0 | north | y - 1 (no move at the border, eq. 34) |
    | 1 | south | y + 1 |
    | 2 | east | x + 1 |
    | 3 | west | x - 1 |
    | 4 | sense | one MEMS reading in the helicopter's cell |
    | 5 | report | declare the belief's argmax (ties uniformly at random, eq. 40) |

    ## Observation Space
    Chosen by ``representation`` (thesis Section 6.1): ``prob``, ``entropy``, ``ego_full``,
    ``ego_<v>`` are flat float32 ``Box(0, 1)`` vectors; ``bins_<k>`` is a ``MultiDiscrete``
    vector (y, x, then a bin index per cell); ``belief_state`` and a ``+argmax`` name are
    ``Box`` vectors too (``(-inf, inf)`` and ``(-1, 1)``). See `leak_env.representations`.

    ## Rewards
    ``step_reward`` (-1) for a move or sense; a report gives ``correct_report_reward`` (0) if
    the declared cell is the leak, else ``wrong_report_reward`` (-1000); the step that reaches
    ``max_steps`` without a report gives ``step_reward + abort_reward`` (-2001), so an aborted
    1000-step episode totals -3000.

    ## Starting State
    Leak uniform over the cells; the helicopter at one of the four corners, uniformly (corners
    may coincide on small grids, the leak may be under the helicopter); no readings, uniform belief.

    ## Episode End
    Terminated by a report, or by the abort after ``max_steps`` actions: the step budget is
    part of the task, so the abort is a termination (not a truncation) and learners must not
    bootstrap through it. The env never truncates by itself.

    ## Info
    With ``info="full"`` (the default), after every step (and reset): ``leak_belief`` and
    ``soft_evidence`` (float64, (rows, cols)), ``reading_counts`` (``"ion"``, ``"cond"``,
    ``"mems"`` -> int (2, rows, cols): [0] true, [1] false readings, cumulative), ``position``
    (y, x) and ``t`` (actions taken); under ``latents="step"`` also ``reading_histograms``
    (sensor -> int (n + 1, rows, cols): ``[k]`` the steps with ``k`` true readings of that
    sensor, reading B's sufficient statistics). At the end also ``outcome`` ("correct", "wrong" or
    "abort"), ``declared`` ((y, x) or None) and ``leak``. With ``info="lean"`` (for learners,
    who read none of the rest) only the three end fields, at the end; ``{}`` before.

    ## Seeding
    ``reset(seed=s)`` fixes the whole episode, and the episodes that later ``reset()`` calls
    start. Each episode has one key, from which separate counter-based streams are derived for
    the world, the fixed-sensor readings, the MEMS readings and report tie-breaks. The readings
    of step ``t`` do not depend on earlier actions, so two policies run on the same seed face
    the same world and the same fixed-sensor readings (common random numbers). The global RNG is
    never used.

    ## Arguments
    Keywords only, `ENV_ARGS` (read by `setup_env`, shared with the vector envs): rows, cols:
    grid shape (>= 1; default 5 x 5). scenario: the DPN sensor model, one of ``corr_corr``
    (default), ``corr_soft``, ``corr_hard``, ``wrong_corr``, ``wrong_soft``, ``wrong_hard`` or
    a `SensorModel`. representation: see above (default ``ego_2``). nature: Mother Nature's
    causal `SensorModel` (default: thesis Tables 1-4, the same in every scenario). info:
    ``"full"`` or ``"lean"``, see Info. time_horizon: the ``+t`` and ``+argmax`` representations' scale
    (>= max_steps),
    ``log2(1 + t) / log2(1 + time_horizon)`` (default None: ``max_steps``; `with_deadline`
    keeps the test episodes' for learning episodes cut shorter). The other keywords are the fields of
    `leak_env.model.ModelParams`, with its defaults: max_steps (1000), p (1.0) and rho (0.2)
    (contamination, eq. 42), step_reward, wrong_report_reward, correct_report_reward,
    abort_reward, and latents: ``"episode"`` (reading A, default: Mother Nature's sensor
    latents drawn once per episode) or ``"step"`` (reading B: drawn afresh every non-report
    step, shared by that step's readings of a sensor in a cell; the DPN is then the exact
    posterior of that network; SPEC.md section 2). render_mode: ``"ansi"`` or ``"rgb_array"``.

    ## Version History
    v0: the thesis's model as pinned down by SPEC.md.
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(self, *, render_mode: str | None = None, **env_args: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is unknown; choose 'ansi' or 'rgb_array'")
        setup = setup_env("LeakDetectionEnv", env_args)
        self.rows, self.cols, self.params, self.tables, self.representation, self.info_mode = setup
        self.render_mode = render_mode
        self.observation_space = self.representation.space
        self.action_space = gym.spaces.Discrete(N_ACTIONS)
        self.state = core.BatchState.empty(1, self.rows, self.cols)
        self._seeded = False
        self._path: list[tuple[int, int]] = []

    def _observed(self, out: tuple) -> tuple[np.ndarray, dict[str, Any]]:
        # The observation and info from `_reset_one` or `_step_one`'s arrays; the path gets the new cell.
        obs, belief, z, ion, cond, mems, y, x, t, outcome = out
        state, pos = self.state, (y, x)
        self._path.append(pos)
        if self.representation.tables is None:  # not compiled with the step: bins, belief_state, +argmax
            obs = self.representation.observe(state)[0]
        if self.info_mode == "lean":
            return obs, end_info(self.tables, state, 0) if outcome else {}
        info: dict[str, Any] = {
            "leak_belief": belief, "soft_evidence": z,
            "reading_counts": {SENSORS[0]: ion, SENSORS[1]: cond, SENSORS[2]: mems}, "position": pos, "t": t,
        }
        if self.tables.latents_per_step:
            info["reading_histograms"] = {s: h[0] for s, h in reading_histograms(self.tables, state).items()}
        if outcome:
            info.update(end_info(self.tables, state, 0))
        return obs, info

    def _compiled_args(self) -> tuple:
        # What `_reset_one` and `_step_one` take after the action: plain tuples (cheap calls, see core).
        rep = self.representation
        return (tuple(vars(self.state).values()), tuple(self.tables),
                *(_NO_TABLES if rep.tables is None else rep.packed()), self.info_mode == "full")

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``seed`` fixes it and the episodes after it."""
        super().reset(seed=seed)
        if seed is not None:
            self.state.root_key[0] = core.root_key(seed)
            self.state.episode[0] = 0
        elif not self._seeded:
            self.state.root_key[0] = self.np_random.integers(0, 2**63, dtype=np.uint64)
        self._seeded = True
        self._path = []
        return self._observed(_reset_one(*self._compiled_args()))

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Take one action; see the class docstring for rewards and episode end."""
        if not self._seeded or self.state.outcome[0] != 0:
            raise RuntimeError("call reset() before step(): the episode has not started or has ended")
        reward, out = _step_one(check_action(action), *self._compiled_args())
        obs, info = self._observed(out)
        return obs, reward, bool(out[-1]), False, info

    def render(self) -> str | np.ndarray | None:
        """Draw the grid: text for ``"ansi"``, an RGB image for ``"rgb_array"``."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode to the env")
            return None
        ended = self.state.outcome[0] != 0
        leak = divmod(int(self.state.leak[0]), self.cols) if ended else None
        declared = int(self.state.declared[0])
        declared_cell = divmod(declared, self.cols) if declared >= 0 else None
        belief = self.state.belief[0].reshape(self.rows, self.cols)
        if self.render_mode == "ansi":
            return render_ansi(belief, self._path[-1], leak, declared_cell)
        return render_rgb(belief, self._path, leak, declared_cell)


_NO_TABLES = (np.zeros(0, np.int64), np.zeros(0))
"""The packed observation tables passed for a representation that is not compiled: none."""


@nb.njit(cache=True, inline="always")
def _outputs(st: tuple, tb: tuple, ints: np.ndarray, weights: np.ndarray, full: bool) -> tuple:
    # A batch of one after a reset or step, as fresh arrays: the observation (empty unless the
    # representation is compiled: ``ints`` from `Representation.packed`), the full info's belief
    # and soft evidence ((rows, cols); (0, 0) unless ``full``) and reading counts (per sensor
    # (2, rows, cols); (2, 0, 0) unless ``full``), then the position, the actions taken and the
    # outcome. One compiled call for all of it: numba types every argument of every call from
    # Python, and separate calls cost the single env more than the step itself
    # (docs/performance.md). Numba's cache tracks only this file: after editing the kernels,
    # observations.py or core.py, clear __pycache__ (docs/developing.md).
    rows, cols = tb.rows, tb.cols
    if ints.shape[0]:
        feats = unpack(ints, weights)
        obs = np.empty((1, feats.size), np.float32)
        features_rows(st.belief, st.pos, st.t, feats, np.zeros(rows * cols + 1), obs)
    else:
        obs = np.empty((1, 0), np.float32)
    shape = (rows, cols) if full else (0, 0)
    belief, z = np.empty(shape), np.empty(shape)
    counts = np.empty((3, 2, *shape), np.int64)
    if full:
        for c in range(rows * cols):
            y, x = c // cols, c % cols
            belief[y, x] = st.belief[0, c]
            z[y, x] = core.cell_soft_evidence(st.llr, 0, c)
            for s in range(3):
                counts[s, 0, y, x] = st.counts[0, s, 0, c]
                counts[s, 1, y, x] = st.counts[0, s, 1, c]
    return obs[0], belief, z, counts[0], counts[1], counts[2], st.pos[0, 0], st.pos[0, 1], st.t[0], st.outcome[0]


@nb.njit(cache=True)
def _reset_one(state: tuple, tables: tuple, ints: np.ndarray, weights: np.ndarray, full: bool) -> tuple:
    # `core.reset` of a batch of one (the same serial kernel), then `_outputs`.
    st, tb = core.StateArrays(*state), core.Tables(*tables)
    kernels.reset_serial(np.ones(1, np.bool_), st, tb)
    return _outputs(st, tb, ints, weights, full)


@nb.njit(cache=True)
def _step_one(action: int, state: tuple, tables: tuple, ints: np.ndarray, weights: np.ndarray, full: bool) -> tuple:
    # `core.step` of a batch of one (the same serial kernel): its reward, then `_outputs`.
    st, tb = core.StateArrays(*state), core.Tables(*tables)
    rewards = np.empty(1)
    kernels.step_serial(np.full(1, action, np.int64), rewards, st, tb)
    return rewards[0], _outputs(st, tb, ints, weights, full)
