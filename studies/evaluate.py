"""A kept model, tested again: ``python -m studies evaluate <folder> --agent dqn --grid 5x5 ...``.

A study run with ``keep_models`` saves each learner's trained model per run seed under
``<folder>/models/<run id>/`` (`studies.agents.model_file`). `kept_run` finds the job of an
agent, grid, scenario and run seed in the folder's ``config.json``, `load_predictor` reads its
model back as a predictor of test episodes, and `evaluate_kept` plays it on the study's bank
(the final bank where the study has one, else the test-block bank; ``episodes`` takes its
first episodes). Greedy play of a reloaded model gives the rows the study recorded for that
run (tested); the printed line is the run's row of the study's tables.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from studies.agents import SB3_ALGOS, model_file
from studies.config import RunSpec, StudyConfig

THESIS_LEARNERS = ("linear_q", "tabular_q")


def kept_run(folder: Path, agent: str, rows: int, cols: int, scenario: str, seed: int,
             representation: str | None = None, gamma: float | None = None) -> RunSpec:
    """The job of ``folder``'s study that trained ``agent`` on that setting with run seed ``seed``.

    A ValueError names what the study has where nothing (or more than one job) matches.
    """
    config = StudyConfig.from_json((Path(folder) / "config.json").read_text())
    runs = [s for s in config.runs() if s.gamma is not None]  # learners only: a reference keeps no model
    wanted = {"agent": agent, "grid": (rows, cols), "scenario": scenario}
    for name, value in wanted.items():
        have = sorted({s.agent if name == "agent" else (s.rows, s.cols) if name == "grid" else s.scenario
                       for s in runs}, key=str)
        if value not in have:
            shown = [f"{r}x{c}" for r, c in have] if name == "grid" else have
            raise ValueError(f"{folder}: no learner job with {name} {_text(value)}; the study has "
                             f"{', '.join(map(str, shown)) or 'no learners'}")
    match = [s for s in runs if s.agent == agent and (s.rows, s.cols) == (rows, cols) and s.scenario == scenario
             and (representation is None or s.representation == representation)
             and (gamma is None or s.gamma == gamma)]
    seeds = sorted({x for s in match for x in s.seeds})
    match = [s for s in match if seed in s.seeds]
    if not match:
        raise ValueError(f"{folder}: {agent} on {rows}x{cols} {scenario} has no run seed {seed}"
                         f"{' with these options' if representation or gamma is not None else ''}; "
                         f"its run seeds are {seeds}")
    if len(match) > 1:
        choices = ", ".join(f"--representation {s.representation} --gamma {s.gamma:g}" for s in match)
        raise ValueError(f"{folder}: several {agent} jobs match; choose one: {choices}")
    return match[0]


def load_predictor(folder: Path, spec: RunSpec, seed: int) -> Any:
    """Run seed ``seed``'s trained model of job ``spec``, as a predictor of test episodes."""
    models = Path(folder) / "models" / spec.run_id
    path = model_file(models, spec.agent, seed)
    if not path.exists():
        if not (Path(folder) / "models").exists() and spec.keep_models:
            # models/ is not committed (.gitignore): a committed folder of a keep_models study has none
            why = (f"the study keeps models, but they are not in {folder} (models/ is not committed); re-run it "
                   f"to make them: python -m studies run {Path(folder) / 'config.json'} --root <another folder>, "
                   f"then evaluate <another folder>/{Path(folder).name}")
        elif not (Path(folder) / "models").exists():
            why = "the study kept no models (run it with --set keep_models=true)"
        else:
            kept = sorted(p.name for p in models.glob("seed*")) if models.exists() else []
            why = (f"{models} holds {', '.join(kept)}" if kept else
                   f"no model of this job was kept under {models.parent} (the job did not finish, or "
                   "ran without keep_models)")
        raise ValueError(f"no kept model {path}: {why}")
    if spec.agent == "linear_q":
        from thesis_agents.linear import LinearQAgent

        return LinearQAgent.load(path, np.random.default_rng(0))
    if spec.agent == "tabular_q":
        from thesis_agents.tabular import TabularQAgent

        return TabularQAgent.load(path, np.random.default_rng(0))
    from baselines.sb3_agents import load_model, test_predictor
    from baselines.sb3_configs import CONFIGS

    config = CONFIGS[SB3_ALGOS[spec.agent]](gamma=spec.gamma, **dict(spec.options))
    return test_predictor(load_model(config, path), config, spec.env_kwargs)


def bank(spec: RunSpec, episodes: int | None = None) -> list[int]:
    """The study's ranking bank of ``spec`` (its final bank, else its test-block bank), cut to ``episodes``."""
    seeds = spec.final_seeds or spec.test_seeds
    if episodes is not None:
        if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= len(seeds):
            raise ValueError(f"episodes must be an integer in [1, {len(seeds)}] (the study's bank); got {episodes!r}")
        seeds = seeds[:episodes]
    return seeds


def evaluate_kept(folder: Path, spec: RunSpec, seed: int, episodes: int | None = None) -> list[dict[str, Any]]:
    """The greedy test rows of run seed ``seed``'s kept model on the study's bank (`bank`)."""
    from leak_env.evaluation import evaluate

    return evaluate(load_predictor(folder, spec, seed), spec.env_kwargs, bank(spec, episodes))


def summary_line(spec: RunSpec, seed: int, tests: Sequence[dict[str, Any]]) -> str:
    """The run's row of the study's tables: mean return, correct and abort rates, length, normalised score."""
    from leak_env.evaluation import bootstrap_ci
    from studies import stats
    from studies.summary import ceiling_return, report_at_once_return

    returns = np.array([r["return"] for r in tests], float)
    low, high = bootstrap_ci(returns, np.random.default_rng(0))
    mean = float(returns.mean())
    score = stats.normalised_score(mean, report_at_once_return(spec.rows, spec.cols),
                                   ceiling_return(spec.rows, spec.cols, spec.latents))
    outcomes = [r["outcome"] for r in tests]
    return (f"{spec.agent} {spec.representation} gamma {spec.gamma:g} {spec.rows}x{spec.cols} {spec.scenario} "
            f"run {seed}, {len(tests)} episodes: return {mean:.1f} [{low:.1f}, {high:.1f}] (over episodes), "
            f"correct {outcomes.count('correct') / len(tests):.3f}, abort {outcomes.count('abort') / len(tests):.3f}, "
            f"length {np.mean([r['length'] for r in tests]):.1f}, normalised {float(score):.3f}")


def _text(value: Any) -> str:
    return f"{value[0]}x{value[1]}" if isinstance(value, tuple) else str(value)
