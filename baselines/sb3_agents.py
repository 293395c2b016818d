"""Stable-Baselines3 learners (DQN, QR-DQN, PPO, RecurrentPPO) trained and tested like the thesis's.

`train_and_evaluate` builds the learner of a config (`baselines.sb3_configs`) on
``leak_env.sb3.LeakDetectionVecEnv`` (SB3's DummyVecEnv when it learns on one env) and
tests its greedy policy (and, for the PPO family, its stochastic policy) on a fixed bank of
seeded episodes after every ``block_steps`` learning env steps (or ``eval_every_episodes``
learning episodes), through
`leak_env.evaluation.evaluate`: the rows are the thesis learners' rows plus the run and
block fields.

What the learner sees while it learns (SPEC.md section 9; the config fields say why):
the env of ``env_kwargs`` with ``max_steps = config.train_max_steps``, rewards multiplied
by ``config.reward_scale``, optionally the time feature. Test episodes run ``env_kwargs``
unchanged (``max_steps`` 1000 by default) and report unscaled returns.

Reproducibility: SB3's ``seed=`` seeds the learning envs (env ``i`` is reset with
``seed + i``), the action space and, as SB3 does, the global torch / NumPy / ``random``
generators; evaluation runs inside a forked torch generator seeded from (seed, block), so
testing, stochastic or not, never changes the learning run. One thread (`single_thread`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numba
import numpy as np
import torch
from gymnasium import spaces
from sb3_contrib import QRDQN, RecurrentPPO
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Logger, configure
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecMonitor
from torch.nn import functional as F

from baselines.sb3_configs import SB3Config
from leak_env.actions import REPORT
from leak_env.env import LeakDetectionEnv, with_deadline
from leak_env.evaluation import TEST_BANK_START, episode_trace, evaluate
from leak_env.sb3 import LeakDetectionVecEnv

ALGORITHM_NAMES = ("dqn", "qrdqn", "ppo", "recurrent_ppo")
__all__ = [
    "ALGORITHM_NAMES", "TEST_BANK_START", "DoubleDQN", "EpisodeAdapter", "ScaleReward", "VecTimeFeature",
    "evaluate_model", "load_model", "make_learning_env", "make_model", "single_thread", "test_predictor",
    "time_feature", "train_and_evaluate",
]


class ScaleReward(VecEnvWrapper):
    """Multiply every reward by a fixed ``scale`` (not a running statistic: the objective stays put)."""

    def __init__(self, venv: VecEnv, scale: float) -> None:
        super().__init__(venv)
        self.scale = float(scale)

    def reset(self) -> np.ndarray:
        """Reset the wrapped env."""
        return self.venv.reset()

    def step_wait(self) -> Any:
        """Step the wrapped env and scale its rewards."""
        obs, rewards, dones, infos = self.venv.step_wait()
        return obs, np.multiply(rewards, self.scale, dtype=np.float32), dones, infos


class VecTimeFeature(VecEnvWrapper):
    """sb3-contrib's ``TimeFeatureWrapper`` at VecEnv level: append ``max(0, 1 - t / horizon)``.

    ``t`` is the number of actions taken in the current episode; the terminal observation of
    a finished episode gets its own final feature.
    """

    def __init__(self, venv: VecEnv, horizon: int) -> None:
        space = venv.observation_space
        assert isinstance(space, spaces.Box) and len(space.shape) == 1, "needs a flat Box observation"
        low = np.append(space.low, 0.0).astype(np.float32)
        high = np.append(space.high, 1.0).astype(np.float32)
        super().__init__(venv, observation_space=spaces.Box(low, high, dtype=np.float32))
        self.horizon = int(horizon)
        self.t = np.zeros(venv.num_envs, np.int64)

    def reset(self) -> np.ndarray:
        """Reset the wrapped env; every episode starts at t = 0."""
        self.t[:] = 0
        return time_feature(self.venv.reset(), self.t, self.horizon)

    def step_wait(self) -> Any:
        """Step the wrapped env; add the feature to observations and terminal observations."""
        obs, rewards, dones, infos = self.venv.step_wait()
        self.t += 1
        if dones.any():  # most steps end no episode: skip the per-env loop
            for i in np.flatnonzero(dones):
                term = infos[i]["terminal_observation"][None]
                infos[i]["terminal_observation"] = time_feature(term, self.t[i : i + 1], self.horizon)[0]
            self.t[dones] = 0
        return time_feature(obs, self.t, self.horizon), rewards, dones, infos


def time_feature(obs: np.ndarray, t: np.ndarray, horizon: int) -> np.ndarray:
    """(n, k) observations and (n,) step counts -> (n, k + 1) with ``max(0, 1 - t / horizon)``."""
    obs = np.asarray(obs)
    out = np.empty((obs.shape[0], obs.shape[1] + 1), np.float32)  # a fresh array, as SB3 needs
    out[:, :-1] = obs
    out[:, -1] = np.maximum(0.0, 1.0 - np.asarray(t, np.float64) / horizon)  # rounded to float32 once
    return out


class DoubleDQN(DQN):
    """SB3's DQN with the double-Q target (van Hasselt et al. 2016).

    The online net picks the next action, the target net values it; everything else is
    SB3's ``DQN.train``.
    """

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """SB3's ``DQN.train`` with ``argmax_a Q_online(s', a)`` valued by ``Q_target``."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses = []
        for _ in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = data.discounts if data.discounts is not None else self.gamma
            with torch.no_grad():
                next_actions = self.q_net(data.next_observations).argmax(dim=1, keepdim=True)
                next_q = torch.gather(self.q_net_target(data.next_observations), 1, next_actions)
                target = data.rewards + (1 - data.dones) * discounts * next_q
            current = torch.gather(self.q_net(data.observations), 1, data.actions.long())
            loss = F.smooth_l1_loss(current, target)
            losses.append(loss.item())
            self.policy.optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))


def single_thread() -> None:
    """One CPU thread for torch and for leak_env's numba kernels (process-wide).

    The kernels are ``parallel=True``; on a batch of one to a few dozen envs, waking their
    thread pool every step costs more than the step, 20 times more on a loaded 2-core machine.
    """
    torch.set_num_threads(1)
    numba.set_num_threads(1)


def make_learning_env(
    config: SB3Config, env_kwargs: Mapping[str, Any], vec_env: str = "auto"
) -> VecEnv:
    """The env a learner learns on: ``env_kwargs`` with ``max_steps = config.train_max_steps``.

    Args:
        config: gives ``n_envs``, ``train_max_steps``, ``reward_scale``, ``time_feature``,
            ``train_reward``.
        env_kwargs: `LeakDetectionEnv` arguments.
        vec_env: ``"batched"`` (`LeakDetectionVecEnv`, one batched call per step),
            ``"dummy"`` (SB3's DummyVecEnv of `LeakDetectionEnv` s; the same episodes) or
            ``"auto"``: batched (measured by `baselines.sb3_benchmark`: its lean step is
            faster than the DummyVecEnv's at every ``n_envs``, 1.2x at one env and 5.7x at 16).

    Returns:
        VecMonitor (unscaled episode returns in ``info["episode"]``, on ``train_reward``) -> `ScaleReward`
        -> `VecTimeFeature` if asked.
    """
    kwargs = {**with_deadline(env_kwargs, config.train_max_steps), "info": "lean"}  # SB3 reads no more
    if vec_env == "auto":
        vec_env = "batched"
    if vec_env == "batched":
        venv: VecEnv = LeakDetectionVecEnv(config.n_envs, report_reward=config.train_reward, **kwargs)
    elif vec_env == "dummy":
        if config.train_reward != "realised":
            raise ValueError(f"train_reward {config.train_reward!r} needs vec_env 'batched' or 'auto'; got 'dummy'")
        venv = DummyVecEnv([lambda: LeakDetectionEnv(**kwargs) for _ in range(config.n_envs)])
    else:
        raise ValueError(f"vec_env {vec_env!r} is unknown; choose 'auto', 'batched' or 'dummy'")
    venv = ScaleReward(VecMonitor(venv), config.reward_scale)
    if config.time_feature:
        venv = VecTimeFeature(venv, config.train_max_steps)
    return venv


def _algorithm(config: SB3Config) -> tuple[type[BaseAlgorithm], str]:
    """The SB3 class and policy of ``config.algo`` (what `make_model` builds and `load_model` reads)."""
    classes = {"dqn": (DoubleDQN if getattr(config, "double_q", False) else DQN, "MlpPolicy"),
               "qrdqn": (QRDQN, "MlpPolicy"), "ppo": (PPO, "MlpPolicy"),
               "recurrent_ppo": (RecurrentPPO, "MlpLstmPolicy")}
    if config.algo not in classes:
        raise ValueError(f"algo {config.algo!r} is unknown; choose one of {', '.join(ALGORITHM_NAMES)}")
    return classes[config.algo]


def make_model(
    config: SB3Config, env: VecEnv, seed: int, log_dir: str | Path | None = None
) -> BaseAlgorithm:
    """The SB3 algorithm of ``config`` on ``env``, on the CPU, seeded with SB3's ``seed=``.

    With ``log_dir``, SB3 writes its CSV (``progress.csv``) and TensorBoard logs there; without,
    it logs nowhere (SB3's own default makes an empty ``SB3-<date>`` folder in the temp
    directory at every ``learn``).
    """
    kwargs = {**config.sb3_kwargs(), "policy_kwargs": config.policy_kwargs(), "seed": seed, "device": "cpu"}
    cls, policy = _algorithm(config)
    model = cls(policy, env, **kwargs)
    if log_dir is not None:
        formats = ["csv", "tensorboard"]
        try:
            import tensorboard  # noqa: F401
        except ImportError as err:
            raise ImportError("log_dir needs the tensorboard package: pip install tensorboard") from err
        model.set_logger(configure(str(log_dir), formats))
    else:
        model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def load_model(config: SB3Config, path: str | Path) -> BaseAlgorithm:
    """A model saved by `train_and_evaluate` (``save_path``), on the CPU; ``config`` is the one it learnt with."""
    return _algorithm(config)[0].load(path, device="cpu")


class EpisodeAdapter:
    """A predictor for `leak_env.evaluation.evaluate` that keeps per-episode memory.

    `evaluate` calls ``predict`` with the observations of the episodes still running, in
    bank order, and passes ``state=None``. This adapter knows which episodes end after each
    call (those it made report, and those reaching ``max_steps``), so it carries each
    running episode's LSTM state (RecurrentPPO) and step count (for the time feature) itself.
    Use one adapter per `evaluate` call; it starts a new bank when the last episode ends.

    Args:
        model: an SB3 model (recurrent or not).
        max_steps: the test episodes' ``max_steps``.
        time_horizon: append `time_feature` with this horizon (None: no feature).
    """

    def __init__(self, model: BaseAlgorithm, max_steps: int, time_horizon: int | None = None) -> None:
        self.model, self.max_steps, self.time_horizon = model, int(max_steps), time_horizon
        self.t = np.zeros(0, np.int64)  # (running,) actions taken by each running episode
        self.memory: tuple[np.ndarray, ...] | None = None  # (layers, running, hidden) each

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """Actions for the running episodes' observations; see the class docstring."""
        n = len(observation)
        starts = np.zeros(n, np.bool_)
        if self.t.size == 0:
            self.t, self.memory, starts[:] = np.zeros(n, np.int64), None, True
        elif n != self.t.size:
            raise RuntimeError(f"expected the observations of {self.t.size} running episodes; got {n}")
        obs = observation if self.time_horizon is None else time_feature(observation, self.t, self.time_horizon)
        actions, memory = self.model.predict(obs, state=self.memory, episode_start=starts,
                                             deterministic=deterministic)
        actions = np.asarray(actions).reshape(n)
        self.t += 1
        keep = (actions != REPORT) & (self.t < self.max_steps)
        self.t = self.t[keep]
        self.memory = None if memory is None else tuple(m[:, keep] for m in memory)
        return actions, None


def evaluate_model(
    model: BaseAlgorithm, config: SB3Config, env_kwargs: Mapping[str, Any], seeds: Sequence[int],
    deterministic: bool = True, torch_seed: int = 0,
) -> list[dict[str, Any]]:
    """Test ``model`` on the bank ``seeds`` through `leak_env.evaluation.evaluate`.

    Recurrent models and time-feature models go through an `EpisodeAdapter`; the others are
    passed to `evaluate` as they are. Sampling (``deterministic=False``) draws from a torch
    generator forked from the global one and seeded with ``torch_seed``.
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(torch_seed)
        return evaluate(test_predictor(model, config, env_kwargs), env_kwargs, seeds, deterministic)


def test_predictor(model: BaseAlgorithm, config: SB3Config, env_kwargs: Mapping[str, Any]) -> Any:
    """``model`` as a predictor of test episodes: in an `EpisodeAdapter` where it needs one."""
    if config.algo == "recurrent_ppo" or config.time_feature:
        max_steps = int(env_kwargs.get("max_steps", 1000))
        return EpisodeAdapter(model, max_steps, config.train_max_steps if config.time_feature else None)
    return model


class _Blocks(BaseCallback):
    """Hands every learning block to ``test``, by episodes or by env steps.

    Without ``block_steps``: after every ``every`` finished learning episodes. With it: at env
    steps ``block_steps, 2 * block_steps, ...`` and ``total``. Steps are SB3's
    ``num_timesteps``, which grows by ``n_envs`` per vectorised step, so the caller makes
    ``block_steps`` and ``total`` multiples of ``n_envs`` and every test lands on its exact step.
    At ``total`` the callback stops learning: PPO would otherwise finish its rollout past the
    budget (the steps it drops are never trained on).
    """

    def __init__(
        self, every: int | None, test: Callable[[dict[str, Any]], None], block_steps: int | None = None,
        total: int = 0,
    ) -> None:
        super().__init__()
        self.every, self.test, self.block_steps, self.total = every, test, block_steps, total
        self.episodes = 0
        self.next_mark = min(block_steps, total) if block_steps else every
        self.block: list[tuple[float, int, str]] = []  # (return, length, outcome) since the last test

    def _on_step(self) -> bool:
        dones, infos = self.locals["dones"], self.locals["infos"]
        for i in np.flatnonzero(dones):
            self.episodes += 1
            ep = infos[i]["episode"]
            self.block.append((float(ep["r"]), int(ep["l"]), str(infos[i].get("outcome"))))
        if self.block_steps:
            if self.num_timesteps >= self.next_mark:
                self.flush()
                self.next_mark = min(self.next_mark + self.block_steps, self.total)
            return self.num_timesteps < self.total
        if self.episodes >= self.next_mark:
            self.flush()
            self.next_mark = (self.episodes // self.every + 1) * self.every
        return True

    def finish(self) -> None:
        """After learning: the episodes since the last test make a last block (episode blocks only)."""
        if self.block and not self.block_steps:
            self.flush()

    def flush(self) -> None:
        """Hand the learning block so far to ``test`` and start a new one."""
        ret, length, outcome = zip(*self.block, strict=True) if self.block else ((), (), ())
        self.test({
            "episodes": len(ret), "steps": int(sum(length)),
            "mean_return": float(np.mean(ret)) if ret else float("nan"),
            "correct": float(np.mean([o == "correct" for o in outcome])) if ret else float("nan"),
            "abort": float(np.mean([o == "abort" for o in outcome])) if ret else float("nan"),
        })
        self.block = []


def check_block_steps(block_steps: int, total_timesteps: int, n_envs: int) -> None:
    """Raise ValueError unless test points every ``block_steps`` can land on exact env steps."""
    for name, value in (("block_steps", block_steps), ("total_timesteps", total_timesteps)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1; got {value!r}")
        if value % n_envs:
            raise ValueError(
                f"{name} must be a multiple of n_envs ({n_envs}): SB3 counts {n_envs} env steps per "
                f"vectorised step, so a test every {value} steps could not land on it exactly; got {value}"
            )


def train_and_evaluate(
    config: SB3Config,
    env_kwargs: Mapping[str, Any],
    test_seeds: Sequence[int],
    seed: int,
    total_timesteps: int,
    eval_every_episodes: int | None = None,
    eval_at_start: bool = False,
    stochastic_eval: bool | None = None,
    log_dir: str | Path | None = None,
    vec_env: str = "auto",
    trace_seed: int | None = None,
    block_steps: int | None = None,
    final_seeds: Sequence[int] = (),
    save_path: str | Path | None = None,
) -> Iterator[dict[str, Any]]:
    """Train one SB3 learner for ``total_timesteps`` env steps, testing it in blocks.

    Args:
        config: the learner (`baselines.sb3_configs`).
        env_kwargs: `LeakDetectionEnv` arguments of the task; test episodes use them as given,
            learning episodes with ``max_steps = config.train_max_steps``.
        test_seeds: the bank (e.g. ``TEST_BANK_START + j``); must not contain a learning env
            seed ``seed .. seed + n_envs - 1``.
        seed: the run seed (SB3's ``seed=``).
        total_timesteps: learning env steps (SB3's ``total_timesteps``).
        eval_every_episodes: test after every this many finished learning episodes (counted
            over all learning envs), and once more at the end of training. Give this or
            ``block_steps``.
        block_steps: test after every this many learning env steps (SB3's ``num_timesteps``)
            and at ``total_timesteps``, where learning stops: every run seed is tested at the
            same steps, as the thesis learners with ``budget="steps"``. It and
            ``total_timesteps`` must be multiples of ``config.n_envs``.
        eval_at_start: also test the untrained policy, as block 0.
        stochastic_eval: also test with sampled actions (default: for PPO and RecurrentPPO).
        log_dir: where SB3 writes its CSV and TensorBoard logs (default: nowhere).
        vec_env: ``"auto"``, ``"batched"`` or ``"dummy"``, see `make_learning_env`.
        trace_seed: also yield, last, one ``kind="episode"`` row: the trained model's greedy
            episode on this seed, its evaluation row and its ``actions`` (space separated,
            `leak_env.evaluation.episode_trace`), enough to replay and draw it.
        final_seeds: after learning, also test the trained model on this bank (the final bank
            of a study, greedy and, where ``stochastic_eval``, sampled): rows with
            ``bank="final"`` and the last block's fields.
        save_path: save the trained model there (SB3's ``model.save``, a ``.zip``).

    Yields:
        Per block, one ``kind="learning"`` row (``episodes``, ``steps``, ``mean_return``
        (unscaled, of learning episodes, on the config's ``train_reward``), ``correct``,
        ``abort``), then one ``kind="test"`` row per test episode (the
        `leak_env.evaluation.ROW_KEYS` and ``deterministic``).
        Every row has ``agent``, ``representation``, ``rows``, ``cols``, ``scenario``,
        ``gamma``, ``train_max_steps``, ``time_feature``, ``run_seed``, ``block`` (1-based;
        0 at start), ``learning_episodes``, ``learning_steps``, ``train_wall_s`` (learning
        time so far, tests excluded) and ``wall_s`` (since the start, tests included). A
        warm-started PPO (``config.warm_start_steps``) is fitted to its teacher's play before
        it learns (`baselines.imitation.warm_start`, inside ``train_wall_s``) and its rows add
        ``warm_start_steps`` (env steps played; not in ``learning_steps``),
        ``warm_start_episodes`` and ``warm_start_accuracy``.
        SB3's ``learn`` is one blocking call (stopping it from a callback would drop a
        transition or a rollout), so the rows come when training ends.
    """
    if (eval_every_episodes is None) == (block_steps is None):
        raise ValueError("give one of eval_every_episodes and block_steps (test blocks by episodes or by steps)")
    if block_steps is not None:
        check_block_steps(block_steps, total_timesteps, config.n_envs)
    elif isinstance(eval_every_episodes, bool) or not isinstance(eval_every_episodes, int) or eval_every_episodes < 1:
        raise ValueError(f"eval_every_episodes must be an integer >= 1; got {eval_every_episodes!r}")
    clash = set(range(seed, seed + config.n_envs)) & {int(s) for s in test_seeds}
    if clash:
        raise ValueError(f"learning env seeds {sorted(clash)} are in the test bank; pick another run seed")
    single_thread()
    env = LeakDetectionEnv(**env_kwargs)
    if not isinstance(env.observation_space, spaces.Box):
        raise ValueError(f"SB3 learners need a continuous representation; got {env.representation.name!r}")
    if stochastic_eval is None:
        stochastic_eval = config.algo in ("ppo", "recurrent_ppo")
    start = time.perf_counter()
    model = make_model(config, make_learning_env(config, env_kwargs, vec_env), seed, log_dir)
    common = {
        "agent": config.algo, "representation": env.representation.name, "rows": env.rows,
        "cols": env.cols, "scenario": env.params.dpn.name, "gamma": config.gamma,
        "train_max_steps": config.train_max_steps, "time_feature": config.time_feature, "run_seed": seed,
    }
    rows: list[dict[str, Any]] = []
    totals = {"block": 0, "learning_episodes": 0, "learning_steps": 0, "test_wall": 0.0}

    def test(learning: dict[str, Any] | None, bank: Sequence[int] = test_seeds, final: bool = False) -> None:
        tick = time.perf_counter()
        if learning is not None:
            totals["block"] += 1
            totals["learning_episodes"] += learning["episodes"]
        totals["learning_steps"] = int(model.num_timesteps)
        info = {
            **common, "block": totals["block"], "learning_episodes": totals["learning_episodes"],
            "learning_steps": totals["learning_steps"],
            "train_wall_s": tick - start - totals["test_wall"], "wall_s": tick - start,
            **({"bank": "final"} if final else {}),
        }
        if learning is not None:
            rows.append({"kind": "learning", **info, **learning})
        # The final bank samples from its own stream: the last block's rows stay as they were.
        torch_seed = int(np.random.SeedSequence([seed, totals["block"], *([1] if final else [])])
                         .generate_state(1)[0])
        for deterministic in (True, False) if stochastic_eval else (True,):
            for row in evaluate_model(model, config, env_kwargs, bank, deterministic, torch_seed):
                rows.append({"kind": "test", **info, "deterministic": deterministic, **row})
        totals["test_wall"] += time.perf_counter() - tick

    if getattr(config, "warm_start_steps", 0):
        from baselines.imitation import warm_start

        warm = warm_start(
            model, config.warm_start_teacher, {**with_deadline(env_kwargs, config.train_max_steps),
                                               "representation": env.representation.name},
            config.warm_start_steps, seed, config.warm_start_rounds, config.warm_start_epochs,
            config.train_max_steps if config.time_feature else None, config.reward_scale, config.gamma)
        common.update(warm)
    if eval_at_start:
        test(None)
    blocks = _Blocks(eval_every_episodes, test, block_steps, total_timesteps)
    model.learn(total_timesteps=total_timesteps, callback=blocks)
    blocks.finish()
    if final_seeds:
        test(None, final_seeds, final=True)
    if save_path is not None:
        model.save(save_path)
    if trace_seed is not None:
        with torch.random.fork_rng(devices=[]):  # greedy, but leave torch's generator untouched anyway
            trace = episode_trace(test_predictor(model, config, env_kwargs), env_kwargs, trace_seed)
        rows.append({
            "kind": "episode", **common, "block": totals["block"],
            "learning_episodes": totals["learning_episodes"], "learning_steps": totals["learning_steps"], **trace,
        })
    yield from rows
