"""``python -m baselines.imitation``: how much of a reference policy a policy of the learners' observation can play.

The SB3 learners of the compare studies end below seek-and-sense and infotaxis, which plan on
the whole belief (`baselines.reference`). This diagnostic separates the two reasons a learner
can fall short: what its observation can express, and what reinforcement learning finds. It
plays a reference policy (the teacher) for a budget of env steps, records the learner's
observation of every state it visits (``--representation``, e.g. compare's ``ego_0`` with the
evidence feature: ``ego_0+t``) beside the teacher's action, fits an MLP of the learners' shape
(64 x 64, tanh) to those pairs (behaviour cloning), and tests the clone closed-loop on the final
bank beside the teacher, paired episode by episode::

    python -m baselines.imitation --rows 3 --cols 3 --representation ego_0+t --seeds 0 1 2 3 4

The train accuracy says which share of the teacher's actions is a function of the observation
at all (where states that look alike get different actions, no policy of that observation can
copy the teacher); the clone's return says what the copy plays. Demonstration episodes use the
seeds from `DEMONSTRATION_BANK_START` (``+ 100,000`` per run seed), apart from the learners',
the test bank and the tuning bank. Deterministic: the same arguments give the same rows on the
same machine type (torch on one thread, its generator seeded from the run seed; the global
random states are not touched).
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from baselines.reference import ReferencePolicy, check_int
from baselines.reference_stats import POLICY_NAMES, TUNABLE, env_params, make_policy, tuned_reference_options
from leak_env import core
from leak_env.actions import REPORT
from leak_env.env import LeakDetectionEnv
from leak_env.evaluation import TEST_BANK_START, Predictor, bank_state, bootstrap_ci, evaluate

DEMONSTRATION_BANK_START = 3_000_000
"""Seed of demonstration episode 0 of run seed 0; run seed ``s`` starts at ``+ RUN_SEED_EPISODES * s``."""
RUN_SEED_EPISODES = 100_000
"""Demonstration episodes a run seed may use, so that no two run seeds share one."""
MAX_RUN_SEED = 9999
"""The largest run seed `check_run` takes: the demonstration seeds of all run seeds stay below
``DEMONSTRATION_BANK_START + RUN_SEED_EPISODES * (MAX_RUN_SEED + 1)`` (about 1e9)."""

COLUMNS = ("rows", "cols", "scenario", "representation", "teacher", "run_seed", "steps", "rounds", "demo_episodes",
           "train_accuracy", "clone_return", "clone_correct_rate", "clone_abort_rate", "clone_length",
           "teacher_return", "diff_mean", "diff_ci_low", "diff_ci_high")
"""Columns of one row per run seed (`clone_row`); ``diff_*``: clone - teacher, paired over the bank."""


class Rollouts(NamedTuple):
    """What `rollouts` recorded: one row per env step."""

    observations: np.ndarray
    """float32 (steps, features): the learner's observation of every state reached."""
    actions: np.ndarray
    """int64 (steps,): the teacher's action in that state (its label)."""
    returns: np.ndarray
    """float64 (steps,): the return (discounted by ``gamma``) from that state to the end of its
    episode, as played (by the teacher, or by the ``actor`` where one plays); an episode cut at
    ``steps`` has the return of its recorded part."""
    episodes: int
    """How many episodes the steps came from."""


def rollouts(
    teacher: Predictor, env_kwargs: Mapping[str, Any], representation: str, steps: int, first_seed: int,
    batch: int = 512, actor: Predictor | None = None, time_horizon: int | None = None,
    whole_episodes: bool = False, gamma: float = 1.0,
) -> Rollouts:
    """``steps`` env steps of the teacher on episodes ``first_seed, first_seed + 1, ...``.

    The episodes are played ``batch`` at a time, side by side, and the recording stops where the
    count reaches ``steps`` (cutting the last batch's episodes there), or, with
    ``whole_episodes``, where the last batch's episodes end (then it holds ``steps`` or more).

    Args:
        teacher: a predictor of ``belief_state`` observations (a reference policy).
        env_kwargs: the arguments of `LeakDetectionEnv` but the representation.
        representation: the learner's observation, recorded in every state.
        steps: env steps to record (>= 1).
        first_seed: seed of the first episode (>= 0).
        batch: episodes played side by side (>= 1).
        actor: a predictor of the recorded observation (e.g. a clone, or an SB3 model) whose greedy
            actions play while the teacher only labels the states it reaches (DAgger's rounds);
            None: the teacher plays.
        time_horizon: append the SB3 learners' time feature ``max(0, 1 - t / time_horizon)``
            (`baselines.sb3_agents.time_feature`) to the recorded observation; None: none.
        whole_episodes: play the last batch's episodes to their end (their returns are whole).
        gamma: the discount of the returns (``r_t + gamma * r_{t+1} + ...``), in [0, 1].
    """
    check_int("steps", steps, 1)
    check_int("first_seed", first_seed, 0)
    check_int("batch", batch, 1)
    if time_horizon is not None:
        check_int("time_horizon", time_horizon, 1)
        from baselines.sb3_agents import time_feature  # the SB3 learners' own feature
    if isinstance(gamma, bool) or not isinstance(gamma, float | int) or not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be a number in [0, 1]; got {gamma!r}")
    env = LeakDetectionEnv(**{**env_kwargs, "representation": "belief_state"})
    learner = LeakDetectionEnv(**{**env_kwargs, "representation": representation}).representation
    obs, actions, ids, rewards, start = [], [], [], [], first_seed
    taken = 0
    while taken < steps:
        state = bank_state(env.tables, range(start, start + batch), 1)
        running = np.ones(batch, np.bool_)
        while running.any() and (taken < steps or whole_episodes):
            label = np.asarray(teacher.predict(env.representation.observe(state))[0], np.int64)
            seen = learner.observe(state).astype(np.float32)
            if time_horizon is not None:
                seen = time_feature(seen, state.t, time_horizon)
            obs.append(seen[running])
            actions.append(label[running])
            ids.append(start + np.flatnonzero(running))
            taken += int(running.sum())
            act = label if actor is None else np.asarray(actor.predict(seen, deterministic=True)[0], np.int64)
            rewards.append(core.step(env.tables, state, np.where(running, act, REPORT))[running])
            running &= state.outcome == 0
        start += batch
    keep = taken if whole_episodes else steps
    episode = np.concatenate(ids)[:keep]
    reward = np.concatenate(rewards)[:keep]
    # Return to go: the rows of an episode lie in step order, so a stable sort by episode groups
    # them in order, and each group is summed backwards from its last step.
    returns = np.empty(keep)
    later, previous = 0.0, -1
    for i in np.argsort(episode, kind="stable")[::-1]:
        later = reward[i] + (gamma * later if episode[i] == previous else 0.0)
        returns[i], previous = later, episode[i]
    return Rollouts(np.concatenate(obs)[:keep], np.concatenate(actions)[:keep], returns,
                    int(np.unique(episode).size))


def demonstrations(
    teacher: Predictor, env_kwargs: Mapping[str, Any], representation: str, steps: int, first_seed: int,
    batch: int = 512, actor: Predictor | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """`rollouts`'s ``(observations, actions, episodes)``, cut at ``steps``: the pairs behaviour cloning fits."""
    recorded = rollouts(teacher, env_kwargs, representation, steps, first_seed, batch, actor)
    return recorded.observations, recorded.actions, recorded.episodes


class ClonedPolicy:
    """An MLP's greedy action for each observation: SB3's predictor protocol (`leak_env.evaluation`)."""

    def __init__(self, net: Any) -> None:
        self.net = net

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Greedy actions for a (n, features) batch (or one observation); ``state`` is passed through."""
        import torch

        obs = np.asarray(observation, np.float32)
        with torch.no_grad():
            actions = self.net(torch.from_numpy(obs.reshape(-1, obs.shape[-1]))).argmax(1).numpy()
        return (actions[0] if obs.ndim == 1 else actions), state


def fit(observations: np.ndarray, actions: np.ndarray, seed: int, epochs: int = 10, hidden: Sequence[int] = (64, 64),
        batch_size: int = 256, learning_rate: float = 1e-3) -> tuple[ClonedPolicy, float]:
    """Behaviour cloning: an MLP (tanh), initialised from ``seed``, fitted by Adam to cross-entropy.

    Sets torch and numba to one thread for the process (`baselines.sb3_agents.single_thread`), so
    that the same pairs give the same clone on the same machine type.

    Args:
        observations: (n, features) float observations, n >= 1.
        actions: (n,) actions in 0..5, the labels.
        seed: seeds the initial weights and the order of the minibatches (>= 0).
        epochs: passes over the pairs (>= 1).
        hidden: widths of the hidden layers (each >= 1).
        batch_size: pairs per Adam step (>= 1).
        learning_rate: Adam's step size (> 0).

    Returns:
        The clone and its accuracy on the pairs it was fitted to.
    """
    import torch

    from baselines.sb3_agents import single_thread

    observations, actions = np.asarray(observations, np.float32), np.asarray(actions)
    if observations.ndim != 2 or observations.shape[0] < 1:
        raise ValueError(f"observations must be a (n, features) array with n >= 1; got shape {observations.shape}")
    if actions.shape != observations.shape[:1] or not np.issubdtype(actions.dtype, np.integer) or (
            actions.min() < 0 or actions.max() > REPORT):
        raise ValueError(f"actions must be {observations.shape[0]} integers in 0..{REPORT}, one per observation")
    check_int("seed", seed, 0)
    check_int("epochs", epochs, 1)
    check_int("batch_size", batch_size, 1)
    for width in hidden:
        check_int("each width of hidden", width, 1)
    if not (isinstance(learning_rate, float | int) and not isinstance(learning_rate, bool) and learning_rate > 0):
        raise ValueError(f"learning_rate must be a number > 0; got {learning_rate!r}")
    actions = actions.astype(np.int64)
    single_thread()
    generator = torch.Generator().manual_seed(int(seed))
    sizes = [observations.shape[1], *hidden]
    layers: list[Any] = []
    with torch.random.fork_rng(devices=[]):  # the layers' own initialisation draws from torch's global generator
        for n_in, n_out in zip(sizes[:-1], sizes[1:], strict=True):
            layers += [torch.nn.Linear(n_in, n_out), torch.nn.Tanh()]
        net = torch.nn.Sequential(*layers, torch.nn.Linear(sizes[-1], REPORT + 1))
    with torch.no_grad():  # initialised again from the run's generator
        for layer in net:
            if isinstance(layer, torch.nn.Linear):
                layer.weight.copy_(torch.randn(layer.weight.shape, generator=generator) / np.sqrt(layer.in_features))
                layer.bias.zero_()
    optimiser = torch.optim.Adam(net.parameters(), lr=learning_rate)
    x, y = torch.from_numpy(observations), torch.from_numpy(actions)
    for _ in range(epochs):
        order = torch.randperm(len(x), generator=generator)
        for lo in range(0, len(x), batch_size):
            rows = order[lo : lo + batch_size]
            loss = torch.nn.functional.cross_entropy(net(x[rows]), y[rows])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
    with torch.no_grad():
        accuracy = float((net(x).argmax(1) == y).double().mean())
    return ClonedPolicy(net), accuracy


def warm_start(model: Any, teacher: str, env_kwargs: Mapping[str, Any], steps: int, run_seed: int,
               rounds: int = 3, epochs: int = 10, time_horizon: int | None = None,
               reward_scale: float = 1.0, gamma: float = 1.0) -> dict[str, Any]:
    """Initialise an SB3 actor-critic (PPO) from a teacher's play, before it learns from the reward.

    Like `clone_row`'s DAgger, on the env the model learns on: ``steps`` env steps are split
    evenly over ``1 + rounds`` collections (`rollouts`, whole episodes): the teacher plays, then
    the model's greedy policy plays while the teacher labels. After each collection the model's
    policy is fitted to the teacher's actions on all the pairs so far (cross-entropy) and its
    value net to the return from each state as played, discounted by ``gamma`` and times
    ``reward_scale`` (squared error), so that PPO's first advantages measure the played policy,
    not a random critic. Adam (step 1e-3, minibatches of 256, ``epochs`` passes), its minibatch
    order drawn from a generator seeded from ``run_seed``: the same arguments give the same
    model on the same machine type.
    The episodes are the demonstration seeds of ``run_seed`` (`DEMONSTRATION_BANK_START`).

    Args:
        model: an SB3 PPO model (its ``policy.evaluate_actions`` gives values and log-probabilities).
        teacher: one of `TEACHERS` (a deterministic reference policy, untuned or tuned).
        env_kwargs: the learning episodes' `LeakDetectionEnv` arguments, the representation included.
        steps: env steps to play (>= 1 + rounds); whole episodes, 64 side by side, so each of the
            ``1 + rounds`` collections plays at least 64 episodes and ends its last batch: a few
            per cent more at tens of thousands of steps, several times more at a few hundred.
        run_seed: the run seed (0..`MAX_RUN_SEED`).
        rounds: DAgger rounds after the teacher's own play (>= 0).
        epochs: passes over the pairs after each collection (>= 1).
        time_horizon: the learner's time feature's horizon (`rollouts`); None: no feature.
        reward_scale: the learner's reward scale (its value net's units).
        gamma: the learner's discount (its value net's returns).

    Returns:
        ``warm_start_steps`` (env steps played), ``warm_start_episodes`` and
        ``warm_start_accuracy`` (the last fit's share of the teacher's actions it picks, greedy).
    """
    import torch

    from baselines.sb3_agents import single_thread

    check_run(teacher, steps, run_seed, 2, epochs, rounds)
    single_thread()
    kwargs = {k: v for k, v in env_kwargs.items() if k != "representation"}
    learner = LeakDetectionEnv(**env_kwargs)
    width = learner.observation_space.shape[0] + (time_horizon is not None)
    if model.observation_space.shape != (width,):
        raise ValueError(f"the model observes {model.observation_space.shape} features; env_kwargs' representation "
                         f"{learner.representation.name!r}{' with the time feature' if time_horizon else ''} "
                         f"gives ({width},): pass the env_kwargs and time_horizon the model learns with")
    policy = teacher_policy(teacher, kwargs)
    first = DEMONSTRATION_BANK_START + RUN_SEED_EPISODES * run_seed
    optimiser = torch.optim.Adam(model.policy.parameters(), lr=1e-3)
    generator = torch.Generator().manual_seed(int(run_seed))
    parts: list[Rollouts] = []
    played = episodes = 0
    for part in collection_steps(steps, rounds):
        actor = model if parts else None
        parts.append(rollouts(policy, kwargs, learner.representation.name, part, first + episodes, batch=64,
                              actor=actor, time_horizon=time_horizon, whole_episodes=True, gamma=gamma))
        played += len(parts[-1].actions)
        episodes += parts[-1].episodes
        check_episodes(steps, episodes)
        x = torch.from_numpy(np.concatenate([r.observations for r in parts]))
        y = torch.from_numpy(np.concatenate([r.actions for r in parts]))
        g = torch.from_numpy(np.concatenate([r.returns for r in parts]) * reward_scale).float()
        model.policy.set_training_mode(True)
        for _ in range(epochs):
            order = torch.randperm(len(x), generator=generator)
            for lo in range(0, len(x), 256):
                rows = order[lo : lo + 256]
                values, log_prob, _ = model.policy.evaluate_actions(x[rows], y[rows])
                loss = -log_prob.mean() + torch.nn.functional.mse_loss(values.flatten(), g[rows])
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
        model.policy.set_training_mode(False)
    with torch.no_grad():
        accuracy = float((model.predict(x.numpy(), deterministic=True)[0] == y.numpy()).mean())
    return {"warm_start_steps": played, "warm_start_episodes": episodes, "warm_start_accuracy": round(accuracy, 4)}


def clone_row(
    rows: int, cols: int, representation: str, teacher: str = "seek", scenario: str = "corr_corr",
    steps: int = 256_000, run_seed: int = 0, episodes: int = 1000, epochs: int = 10, max_steps: int = 1000,
    rounds: int = 3,
) -> dict[str, Any]:
    """One run: demonstrations, fit, then clone and teacher on the first ``episodes`` of the final bank.

    The ``steps`` are split evenly over ``1 + rounds`` collections: the teacher's own play, then
    ``rounds`` rounds of DAgger (Ross et al. 2011), where the clone of the pairs so far plays and
    the teacher labels the states it reaches, and the clone is fitted again to all the pairs.
    Plain behaviour cloning (``rounds=0``) never sees the states its own mistakes lead to: a clone
    that once fails to report where the teacher would have can sense to the abort. The row has
    `COLUMNS`; the interval of ``diff_mean`` is a 95% bootstrap interval over the bank's episodes
    (`leak_env.evaluation.bootstrap_ci`, its generator seeded from ``run_seed``).
    """
    check_run(teacher, steps, run_seed, episodes, epochs, rounds)
    env_kwargs = {"rows": rows, "cols": cols, "scenario": scenario, "max_steps": max_steps}
    policy = teacher_policy(teacher, env_kwargs)
    first, clone = DEMONSTRATION_BANK_START + RUN_SEED_EPISODES * run_seed, None
    obs, actions, demo_episodes = [], [], 0
    for part in collection_steps(steps, rounds):
        more = demonstrations(policy, env_kwargs, representation, part, first + demo_episodes, actor=clone)
        obs.append(more[0])
        actions.append(more[1])
        demo_episodes += more[2]
        check_episodes(steps, demo_episodes)
        clone, accuracy = fit(np.concatenate(obs), np.concatenate(actions), run_seed, epochs)
    bank = range(TEST_BANK_START, TEST_BANK_START + episodes)
    played = evaluate(clone, {**env_kwargs, "representation": representation}, bank)
    taught = evaluate(policy, {**env_kwargs, "representation": "belief_state"}, bank)
    ours, theirs = (np.array([row["return"] for row in bank_rows]) for bank_rows in (played, taught))
    low, high = bootstrap_ci(ours - theirs, np.random.default_rng(run_seed))
    return {
        "rows": rows, "cols": cols, "scenario": scenario, "representation": representation, "teacher": teacher,
        "run_seed": run_seed, "steps": steps, "rounds": rounds, "demo_episodes": demo_episodes,
        "train_accuracy": round(accuracy, 4),
        "clone_return": round(float(ours.mean()), 3),
        "clone_correct_rate": round(float(np.mean([r["outcome"] == "correct" for r in played])), 4),
        "clone_abort_rate": round(float(np.mean([r["outcome"] == "abort" for r in played])), 4),
        "clone_length": round(float(np.mean([r["length"] for r in played])), 2),
        "teacher_return": round(float(theirs.mean()), 3), "diff_mean": round(float((ours - theirs).mean()), 3),
        "diff_ci_low": round(low, 3), "diff_ci_high": round(high, 3),
    }


TEACHERS = (*(n for n in POLICY_NAMES if n != "random"), *(f"{n}_tuned" for n in TUNABLE))
"""The teachers: every deterministic reference policy, untuned or (``<policy>_tuned``) with the
parameters tuned for the learner's grid, scenario and reading (`tuned_reference_options`)."""


def check_teacher(teacher: Any, name: str = "teacher") -> None:
    """Raise a ValueError naming ``name`` unless ``teacher`` is one of `TEACHERS`."""
    if teacher not in TEACHERS:
        raise ValueError(f"{name} {teacher!r} is not a deterministic reference policy; choose one of "
                         f"{', '.join(TEACHERS)}")


def teacher_policy(teacher: str, env_kwargs: Mapping[str, Any]) -> ReferencePolicy:
    """The policy of `TEACHERS` ``teacher`` on the env of ``env_kwargs`` (a tuned one reads its setting's file)."""
    kwargs = {**env_kwargs, "representation": "belief_state"}
    rows, cols, params = kwargs["rows"], kwargs["cols"], env_params(kwargs)
    if teacher.endswith("_tuned"):
        policy = teacher.removesuffix("_tuned")
        options = tuned_reference_options(policy, rows, cols, kwargs.get("scenario", "corr_corr"),
                                          kwargs.get("latents", "episode"))
        return make_policy(policy, rows, cols, params, **options)
    return make_policy(teacher, rows, cols, params)


def collection_steps(steps: int, rounds: int) -> list[int]:
    """The steps of each of ``1 + rounds`` collections (the teacher's play, then DAgger's rounds): an even split."""
    return [int(part) for part in np.diff(np.linspace(0, steps, rounds + 2).round().astype(int))]


def check_episodes(steps: int, episodes: int) -> None:
    """Raise a ValueError where ``steps`` took more demonstration episodes than a run seed has."""
    if episodes > RUN_SEED_EPISODES:
        raise ValueError(f"steps: {steps:,} steps took more than the {RUN_SEED_EPISODES:,} demonstration "
                         "episodes of a run seed (its episodes would be another run seed's); use fewer")


def check_run(teacher: str, steps: int, run_seed: int, episodes: int, epochs: int, rounds: int) -> None:
    """The ValueError of `clone_row`'s first bad argument, before anything runs."""
    check_teacher(teacher)
    check_int("steps", steps, 1)
    check_int("run_seed", run_seed, 0, MAX_RUN_SEED, f" (its demonstrations start at {DEMONSTRATION_BANK_START:,} "
               f"+ {RUN_SEED_EPISODES:,} * run_seed)")
    check_int("episodes", episodes, 2, why=" (a paired interval needs two)")
    check_int("epochs", epochs, 1)
    check_int("rounds", rounds, 0, steps - 1, " (DAgger rounds; each needs a step)")


def write_rows(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    """Write the rows as CSV in one step (`leak_env.files.atomic_write`): never half a file."""
    from leak_env.files import atomic_write

    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write(path, text.getvalue())


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line (see the module docstring)."""
    from leak_env.cli_help import HelpFormatter

    parser = argparse.ArgumentParser(prog="python -m baselines.imitation", description=__doc__,
                                     formatter_class=HelpFormatter)
    parser.add_argument("--rows", type=int, default=3, help="grid rows")
    parser.add_argument("--cols", type=int, default=3, help="grid columns")
    parser.add_argument("--representation", default="ego_0+t", help="the learner's observation")
    parser.add_argument("--teacher", default="seek", help="a deterministic reference policy")
    parser.add_argument("--scenario", default="corr_corr", help="the DPN sensor model (SPEC.md section 3)")
    parser.add_argument("--steps", type=int, default=256_000, help="env steps of demonstrations (compare's budget)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4], help="run seeds")
    parser.add_argument("--episodes", type=int, default=1000, help="episodes of the final bank")
    parser.add_argument("--epochs", type=int, default=10, help="passes over the pairs per fit")
    parser.add_argument("--rounds", type=int, default=3, help="DAgger rounds (0: plain behaviour cloning)")
    parser.add_argument("--out", type=Path, default=None, help="CSV of the rows (default: print only)")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Run every seed, print a row each and the mean over seeds; ``--out`` holds the finished rows."""
    args = parse_args(argv)
    out: list[dict[str, Any]] = []
    try:
        for seed in args.seeds:  # every seed's arguments are checked before the first one runs
            check_run(args.teacher, args.steps, seed, args.episodes, args.epochs, args.rounds)
        for seed in args.seeds:
            r = clone_row(args.rows, args.cols, args.representation, args.teacher, args.scenario,
                          args.steps, seed, args.episodes, args.epochs, rounds=args.rounds)
            out.append(r)
            if args.out is not None:  # rewritten whole after each seed: an interruption keeps the finished ones
                write_rows(args.out, out)
            print(f"seed {seed}: accuracy {r['train_accuracy']:.3f}, clone {r['clone_return']:.1f} "
                  f"(aborts {100 * r['clone_abort_rate']:.1f}%), {args.teacher} {r['teacher_return']:.1f}, "
                  f"clone - {args.teacher} {r['diff_mean']:.1f} [{r['diff_ci_low']:.1f}, {r['diff_ci_high']:.1f}]",
                  flush=True)
    except ValueError as err:
        print(f"python -m baselines.imitation: error: {err}", file=sys.stderr)
        return 2
    diffs = np.array([r["diff_mean"] for r in out])
    if diffs.size > 1:
        low, high = bootstrap_ci(diffs, np.random.default_rng(0))
        print(f"mean over {diffs.size} seeds: clone - {args.teacher} {diffs.mean():.1f} [{low:.1f}, {high:.1f}] "
              f"(bootstrap over seeds)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
