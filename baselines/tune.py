"""Optuna tuning of the SB3 learners: ``python -m baselines.tune --algo dqn --rows 3 --cols 3 ...``.

Each trial trains one run (`baselines.sb3_agents.train_and_evaluate`) for ``--timesteps``
env steps from a config sampled around the algorithm's defaults, then tests its final policy
on a *validation* bank, seeds ``VALIDATION_START + j``, disjoint from the test bank
(``TEST_BANK_START + j``) and from every learning env seed (trial ``k`` uses run seed
``RUN_SEED_START + 100 * k``). The objective is the validation bank's mean return
(greedy, or the better of greedy and stochastic with ``--objective best``; ``--score
expected_return`` scores each episode by its expected return given the readings instead). Trials start from
the algorithm's defaults with ``--base`` on top (a JSON object of config fields, e.g. the
compare preset's 16 envs for DQN), so a study tunes the setting it will run. The best config,
with the study's record, is written as JSON to ``--out`` (e.g. ``baselines/configs/``); it
loads with `baselines.sb3_configs.load_config`. Sampling is seeded (TPE, ``--sampler-seed``).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from baselines.arithmetic import TORCH_ARITHMETIC, pin_torch_arithmetic
from baselines.sb3_configs import CONFIGS, SB3Config
from leak_env.cli_help import HelpFormatter
from leak_env.env import LeakDetectionEnv
from leak_env.evaluation import TUNING_BANK_START
from leak_env.model import LATENT_READINGS

if TYPE_CHECKING:
    import optuna

VALIDATION_START = TUNING_BANK_START
"""Seed of validation episode 0: leak_env's tuning bank (2,000,000; the test bank starts at 1,000,000)."""
RUN_SEED_START = 10_000
"""Run seed of trial 0; trial ``k`` uses ``RUN_SEED_START + 100 * k``."""

NET_ARCHS = {"64": (64,), "64x64": (64, 64), "128x128": (128, 128)}
LARGE_BATCH_ENVS = 256
"""From this many envs on, PPO's trials sample the large-batch space (16-step rollouts and minibatches
of thousands, as `studies.agents.LARGE_BATCH`), whose budgets are millions of env steps."""
SCORES = ("return", "expected_return")
"""What a trial's validation episodes are scored by: the realised return, or the expected return
given the readings (the same expectation, far less noise: `leak_env.evaluation.report_adjustment`)."""


def sample_config(trial: optuna.Trial, base: SB3Config) -> SB3Config:
    """A config near ``base``: the fields that mattered in short runs of this env."""
    large = base.algo == "ppo" and base.n_envs >= LARGE_BATCH_ENVS
    common: dict[str, Any] = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "train_max_steps": trial.suggest_categorical("train_max_steps", [50, 100, 150] if large else [20, 30, 50, 100]),
        "time_feature": trial.suggest_categorical("time_feature", [False, True]),
    }
    if base.algo != "recurrent_ppo":
        common["net_arch"] = NET_ARCHS[trial.suggest_categorical("net_arch", list(NET_ARCHS))]
    if base.algo in ("dqn", "qrdqn"):
        common.update(
            batch_size=trial.suggest_categorical("batch_size", [32, 64, 128]),
            target_update_interval=trial.suggest_categorical("target_update_interval", [250, 500, 1000, 2000]),
            n_steps=trial.suggest_categorical("n_steps", [1, 5, 10, 20]),
            exploration_fraction=trial.suggest_float("exploration_fraction", 0.1, 0.5),
            exploration_final_eps=trial.suggest_categorical("exploration_final_eps", [0.01, 0.02, 0.05]),
        )
    elif large:  # many envs: short rollouts, big minibatches (`studies.agents.LARGE_BATCH`)
        common.update(
            n_steps=trial.suggest_categorical("n_steps", [8, 16, 32]),
            batch_size=trial.suggest_categorical("batch_size", [1024, 2048, 4096, 8192]),
            n_epochs=trial.suggest_categorical("n_epochs", [2, 4, 8]),
            gae_lambda=trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98, 1.0]),
            ent_coef=trial.suggest_float("ent_coef", 1e-4, 3e-2, log=True),
            clip_range=trial.suggest_float("clip_range", 0.1, 0.3),
        )
    else:
        common.update(
            n_steps=trial.suggest_categorical("n_steps", [64, 128, 256]),
            batch_size=trial.suggest_categorical("batch_size", [128, 256, 512]),
            n_epochs=trial.suggest_categorical("n_epochs", [4, 10]),
            gae_lambda=trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98, 1.0]),
            ent_coef=trial.suggest_float("ent_coef", 1e-4, 3e-2, log=True),
            clip_range=trial.suggest_float("clip_range", 0.1, 0.3),
        )
    return replace(base, **common)


def base_params(base: SB3Config) -> dict[str, Any]:
    """The trial parameters that reproduce ``base`` (to enqueue it as trial 0)."""
    names = ["learning_rate", "train_max_steps", "time_feature", "batch_size", "n_steps"]
    if base.algo in ("dqn", "qrdqn"):
        names += ["target_update_interval", "exploration_fraction", "exploration_final_eps"]
    else:
        names += ["n_epochs", "gae_lambda", "ent_coef", "clip_range"]
    params = {name: getattr(base, name) for name in names}
    if base.algo != "recurrent_ppo":
        params["net_arch"] = next(k for k, v in NET_ARCHS.items() if v == tuple(base.net_arch))
    return params


def objective_value(rows: list[dict[str, Any]], objective: str, score: str = "return") -> float:
    """Mean ``score`` of the last block's test rows, greedy (or the better of both with ``best``)."""
    last = max(r["block"] for r in rows)
    means = {}
    for det in (True, False):
        returns = [r[score] for r in rows if r["kind"] == "test" and r["block"] == last
                   and r["deterministic"] is det]
        if returns:
            means[det] = float(np.mean(returns))
    return means[True] if objective == "greedy" else max(means.values())


def build_parser() -> argparse.ArgumentParser:
    """The command line; building and parsing it imports no torch or Optuna (`main` does, to tune)."""
    parser = argparse.ArgumentParser(prog="python -m baselines.tune", description=__doc__,
                                     formatter_class=HelpFormatter)
    parser.add_argument("--algo", choices=sorted(CONFIGS), required=True, help="the SB3 learner to tune")
    parser.add_argument("--rows", type=int, default=3, help="grid rows")
    parser.add_argument("--cols", type=int, default=3, help="grid columns")
    parser.add_argument("--scenario", default="corr_corr", help="DPN sensor model")
    parser.add_argument("--representation", default="prob", help="observation")
    parser.add_argument("--max-steps", type=int, default=1000, help="of validation episodes")
    # The trials and budget of the committed tuned files (the commands of baselines/configs/README.md).
    parser.add_argument("--timesteps", type=int, default=51_200,
                        help="learning env steps per trial (two of compare's test blocks)")
    parser.add_argument("--trials", type=int, default=30, help="Optuna trials (trial 0: the defaults)")
    parser.add_argument("--validation-episodes", type=int, default=200, help="validation episodes per trial")
    parser.add_argument("--objective", choices=["greedy", "best"], default="greedy",
                        help="greedy test return, or the better of greedy and sampled")
    parser.add_argument("--score", choices=SCORES, default="return",
                        help="what a validation episode scores: its return or its expected return given the readings")
    parser.add_argument("--latents", choices=LATENT_READINGS, default="episode",
                        help="Mother Nature's reading (episode: A, step: B)")
    parser.add_argument("--torch-arithmetic", choices=tuple(TORCH_ARITHMETIC), default="default",
                        help="torch's CPU arithmetic, pinned before torch loads (baselines.arithmetic)")
    parser.add_argument("--sampler-seed", type=int, default=0, help="seed of the TPE sampler")
    parser.add_argument("--base", default="{}",
                        help="JSON object of config fields the trials start from, over the defaults "
                             "(e.g. '{\"n_envs\": 16, \"train_freq\": 1}')")
    parser.add_argument("--out", type=Path, required=True, help="JSON file for the best config")
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    """Run the study and write the best config."""
    parser = build_parser()
    args = parser.parse_args(argv)
    for flag, minimum in (("--timesteps", 1), ("--trials", 1), ("--validation-episodes", 1), ("--max-steps", 1),
                          ("--sampler-seed", 0)):
        value = getattr(args, flag[2:].replace("-", "_"))
        if value < minimum:
            parser.error(f"{flag} must be an integer >= {minimum}; got {value}")
    if args.out.is_dir():
        parser.error(f"--out {args.out} is a directory; give a file name, e.g. {args.out / 'best.json'}")
    env_kwargs = dict(rows=args.rows, cols=args.cols, scenario=args.scenario,
                      representation=args.representation, max_steps=args.max_steps, latents=args.latents)
    try:
        LeakDetectionEnv(**env_kwargs)  # a bad grid or scenario is an error now, not in trial 0
    except ValueError as err:
        parser.error(str(err))
    try:
        base_fields = json.loads(args.base)
        if not isinstance(base_fields, dict):
            raise ValueError(f"it is a {type(base_fields).__name__}, not a JSON object")
        base = CONFIGS[args.algo].from_dict(base_fields)
    except ValueError as err:  # json.JSONDecodeError is a ValueError
        parser.error(f"--base {args.base!r}: {err}")
    seeds = [VALIDATION_START + j for j in range(args.validation_episodes)]
    pin_torch_arithmetic(args.torch_arithmetic)  # before torch loads
    import optuna  # after the checks, like the training loop

    from baselines.sb3_agents import train_and_evaluate  # torch and SB3: seconds, so after the checks

    def objective(trial: optuna.Trial) -> float:
        config = sample_config(trial, base)
        trial.set_user_attr("config", config.to_dict())
        start = time.perf_counter()
        rows = list(train_and_evaluate(config, env_kwargs, seeds, RUN_SEED_START + 100 * trial.number,
                                       args.timesteps, eval_every_episodes=10**9))
        value = objective_value(rows, args.objective, args.score)
        trial.set_user_attr("wall_s", time.perf_counter() - start)
        print(f"trial {trial.number}: {value:.1f} ({time.perf_counter() - start:.0f} s) {trial.params}", flush=True)
        return value

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=args.sampler_seed))
    study.enqueue_trial(base_params(base))  # trial 0: the defaults
    study.optimize(objective, n_trials=args.trials)
    best = study.best_trial
    record = {
        "config": best.user_attrs["config"], "env_kwargs": env_kwargs, "base": base_fields,
        "validation_mean_return": best.value,
        "objective": args.objective, "score": args.score, "torch_arithmetic": args.torch_arithmetic,
        "timesteps": args.timesteps, "trials": args.trials,
        "validation_seeds": {"start": VALIDATION_START, "count": args.validation_episodes},
        "run_seed": RUN_SEED_START + 100 * best.number, "sampler_seed": args.sampler_seed,
        "all_trials": [{"value": t.value, "params": t.params, "wall_s": t.user_attrs.get("wall_s")}
                       for t in study.trials],
    }
    from leak_env.files import atomic_write

    atomic_write(args.out, json.dumps(record, indent=2) + "\n")  # a stopped tuner leaves no half file
    print(f"best {best.value:.1f}: {best.params} -> {args.out}")


if __name__ == "__main__":
    main()
