"""The agents a study can run, by name: what each accepts and how one job of it runs.

Each adapter turns a `RunSpec` into the agent's own config and training loop and yields its
rows unchanged (``kind`` ``"test"`` per test episode, ``"learning"`` per learning block);
the harness adds the study's factors. A learner's job also yields one ``"episode"`` row: the
actions of its trained greedy agent (first run seed) on the first test episode, which
`studies.figures` replays to draw a trained agent's episode. With ``final_test_episodes``
every agent also plays the final bank after its last block (rows with ``bank="final"``).
With ``keep_models`` a learner saves each run seed's trained model in the folder the harness
gives it (`model_file` names the files). Agents are imported only when a job runs, so a study
of reference policies needs no torch.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # annotations only: studies.config imports this registry
    from studies.config import RunSpec

Rows = Iterator[dict[str, Any]]
Runner = Callable[["RunSpec", "Path | None"], Rows]
"""Runs one job (its spec, and the folder to save its models in, or None) and yields its rows."""


def model_file(models: Path, agent: str, seed: int) -> Path:
    """Where a job saves the model of one run seed: SB3 learners a ``.zip``, the others ``.npz``."""
    return Path(models) / f"seed{seed}{'.npz' if agent in ('linear_q', 'tabular_q') else '.zip'}"


SB3_LEARNERS = ("dqn", "qrdqn", "ppo", "recurrent_ppo")
"""The SB3 algorithms (`baselines.sb3_configs.CONFIGS`), each an agent of its own name."""
WARM_STARTED = {"ppo_bc": ("ppo", {"warm_start_teacher": "seek", "warm_start_steps": 64_000})}
"""SB3 agents that start from a teacher's play: agent -> (algorithm, its options under ``agent_options``).
``ppo_bc`` is PPO whose policy and value nets are first fitted to seek-and-sense's play on the
learner's own observation (behaviour cloning with DAgger rounds, `baselines.imitation.warm_start`),
then learns from the reward like ``ppo``; its 64,000 env steps of demonstrations are not learning
steps (its rows record them in ``warm_start_steps``)."""
LARGE_BATCH = {"ppo_scale": ("ppo", {"n_envs": 1024, "n_steps": 16, "batch_size": 4096, "n_epochs": 4})}
"""SB3 agents that learn on many envs at once: agent -> (algorithm, its default options). ``ppo_scale``
is PPO on 1,024 batched envs with 16-step rollouts (16,384 env steps a rollout), minibatches of
4,096 and 4 epochs: 8 to 11 times the env steps per second of ``ppo``'s 16 envs on one core
(``python -m baselines.sb3_benchmark --scale``), for budgets of millions of env steps. Untuned."""
VARIANTS = {**WARM_STARTED, **LARGE_BATCH}
"""SB3 agents that are an algorithm with default options of their own."""
SB3_ALGOS = {**{algo: algo for algo in SB3_LEARNERS}, **{a: algo for a, (algo, _) in VARIANTS.items()}}
"""SB3 agent -> its algorithm."""
TUNED_CONFIGS = Path(__file__).resolve().parent.parent / "baselines" / "configs"
"""Where `StudyConfig.tuned_configs` reads the SB3 learners' tuned configs (`tuned_file`)."""


def tuned_file(agent: str, rows: int, cols: int, representation: str) -> Path:
    """The tuned config of an SB3 learner on a grid and representation: ``<name>_<R>x<C>_<rep>.json``.

    ``<name>`` is a large-batch agent's own (`LARGE_BATCH`: ``ppo_scale_3x3_ego_0.json``, tuned
    at its scale), any other agent's algorithm (a warm-started agent reads its algorithm's file).
    """
    name = agent if agent in LARGE_BATCH else SB3_ALGOS.get(agent, agent)
    return TUNED_CONFIGS / f"{name}_{rows}x{cols}_{representation}.json"


def tuned_options(agent: str, rows: int, cols: int, representation: str) -> dict[str, Any]:
    """The fields of `tuned_file` (written by ``python -m baselines.tune``) as ``agent_options``.

    Every field of the tuned config but ``algo`` and ``gamma`` (the study sets the discount); a
    missing file is a ValueError naming it and the command that writes it.
    """
    algo = SB3_ALGOS[agent]
    path = tuned_file(agent, rows, cols, representation)
    if not path.is_file():
        base = f" --base '{json.dumps(LARGE_BATCH[agent][1])}'" if agent in LARGE_BATCH else ""
        raise ValueError(
            f"tuned_configs: {path} does not exist; write it with python -m baselines.tune --algo {algo} "
            f"--rows {rows} --cols {cols} --representation {representation}{base} --out {path}, "
            f"or set tuned_configs to false")
    from baselines.sb3_configs import config_from_dict  # dataclasses only: no torch

    record = json.loads(path.read_text())  # the tuner's record (`baselines.sb3_configs.load_config`'s format)
    config = config_from_dict(record.get("config", record))
    if config.algo != algo:
        raise ValueError(f"tuned_configs: {path} holds a {config.algo!r} config, not {algo!r}")
    tuned_on = record.get("env_kwargs", {})  # where the tuned file says what it was tuned on
    wanted = {"rows": rows, "cols": cols, "representation": representation}
    wrong = {k: tuned_on[k] for k in wanted if k in tuned_on and tuned_on[k] != wanted[k]}
    if wrong:
        raise ValueError(f"tuned_configs: {path} was tuned on {wrong}, not {({k: wanted[k] for k in wrong})}")
    given = record.get("config", record)  # fields added to the config class later keep their defaults
    fields = config.to_dict().items()
    return {k: tuple(v) if isinstance(v, list) else v for k, v in fields if k in given and k not in ("algo", "gamma")}


def _not_binned(rep: str) -> bool:  # the SB3 learners' MLPs also read belief_state and the '+argmax' names
    return not rep.startswith("bins_")


def _continuous(rep: str) -> bool:  # the thesis learners read the compiled features (`Representation.tables`)
    return _not_binned(rep) and rep != "belief_state" and not rep.endswith("+argmax")


@dataclass(frozen=True)
class AgentSpec:
    """How a study treats one agent."""

    run: Runner
    """Runs one job and yields its rows."""
    learns: bool = True
    """False for reference policies: no learning episodes, no gamma."""
    accepts: Callable[[str], bool] = _continuous
    """Which representations the agent can use."""
    default_representation: str = "ego_0"
    """Used when the study lists none the agent accepts."""
    fixed_representation: bool = False
    """True when the agent always uses ``default_representation``."""
    batches_seeds: bool = False
    """True when all run seeds of a setting run as lanes of one job."""
    options: Callable[[], tuple[type | None, tuple[str, ...]]] = lambda: (None, ())
    """The agent's config class (None: it takes no options) and the fields the study sets itself;
    ``agent_options`` may override the class's other fields (`check_options`)."""
    defaults: tuple[tuple[str, Any], ...] = ()
    """Options the agent takes unless ``agent_options`` gives others (a study's jobs record them)."""

    def check_options(self, agent: str, options: Any) -> None:
        """Raise a ValueError naming an unknown or invalid key of ``agent_options[agent]``."""
        config_cls, reserved = self.options()
        allowed = [] if config_cls is None else [f.name for f in fields(config_cls) if f.name not in reserved]
        if not isinstance(options, dict):
            raise ValueError(f"agent_options[{agent!r}] must map option names to values; got {options!r}")
        unknown = sorted(set(options) - set(allowed))
        if unknown:
            raise ValueError(f"agent_options[{agent!r}] has unknown key(s) {unknown}; "
                             f"{agent} takes {', '.join(allowed) or 'no options'}")
        if options or self.defaults:
            try:
                config_cls(**{**dict(self.defaults), **options})
            except (TypeError, ValueError) as err:
                raise ValueError(f"agent_options[{agent!r}]: {err}") from None


def _thesis(learner: str) -> Runner:
    def run(spec: RunSpec, models: Path | None = None) -> Rows:
        from thesis_agents import AgentConfig, Protocol, run_lanes

        config = AgentConfig(learner=learner, gamma=spec.gamma, **dict(spec.options))
        if spec.budget == "steps":
            budget = {"learning_episodes": 0, "learning_steps": spec.timesteps,
                      "test_every_steps": spec.block_steps}
        else:
            budget = {"learning_episodes": spec.learning_episodes, "test_every": spec.block_episodes}
        protocol = Protocol(**budget, test_episodes=spec.test_episodes, test_bank_start=spec.test_bank_start,
                            final_test_episodes=spec.final_test_episodes)
        trained: list[Any] = []  # the lanes' agents (they read the live values)

        def keep(_block: int, agents: list[Any]) -> None:
            trained[:] = agents

        last: dict[str, Any] = {}
        for row in run_lanes(config, spec.env_kwargs, spec.seeds, protocol, after_block=keep):
            if row["kind"] == "learning" and row["run_seed"] == spec.seeds[0]:
                last = row
            yield row
        if models is not None:
            Path(models).mkdir(parents=True, exist_ok=True)
            for seed, agent in zip(spec.seeds, trained, strict=True):
                agent.save(model_file(models, spec.agent, seed))
        if trained and spec.test_seeds:
            yield _episode_row(last, trained[0], spec)

    return run


def _episode_row(learning: dict[str, Any], agent: Any, spec: RunSpec) -> dict[str, Any]:
    from leak_env.evaluation import episode_trace

    keep = ("run_seed", "block", "learning_episodes", "learning_steps")
    trace = episode_trace(agent, spec.env_kwargs, spec.test_seeds[0])
    return {"kind": "episode", **{k: learning[k] for k in keep}, **trace}


TUNED_REFERENCES = {f"{name}_tuned": name for name in ("wait", "seek", "centre", "infotaxis")}
"""Reference agents that read their parameters per setting: agent -> the policy it plays.
``seek_tuned`` is seek-and-sense with the threshold and sense budget that
``python -m baselines.reference_eval tune-files`` chose for the run's grid, scenario and reading
(``baselines/configs/references/``, `baselines.reference_stats.tuned_reference_options`); a
missing file is an error when the study is configured. The untuned policies keep their names
(``seek`` ...), so committed studies keep their meaning and a study can run both side by side;
a run records the tuned values among its options (editing a tuned file gives its runs new ids)."""


def tuned_reference(agent: str, rows: int, cols: int, scenario: str, latents: str) -> dict[str, Any]:
    """The tuned options of a `TUNED_REFERENCES` agent on one setting (a ValueError names a missing file)."""
    from baselines.reference_stats import tuned_reference_options

    return tuned_reference_options(TUNED_REFERENCES[agent], rows, cols, scenario, latents)


def _reference(name: str) -> Runner:
    def run(spec: RunSpec, models: Path | None = None) -> Rows:
        from baselines import make_policy
        from baselines.reference_stats import env_params
        from leak_env.evaluation import evaluate

        env_kwargs = {**spec.env_kwargs, "representation": "belief_state"}
        played: list[dict[str, Any]] = []  # a deterministic policy's rows: the same for every run seed
        for seed in spec.seeds:
            if name == "random" or not played:
                options = dict(spec.options)
                if name == "random":
                    options["seed"] = seed
                policy = make_policy(name, spec.rows, spec.cols, env_params(env_kwargs), **options)
                played = evaluate(policy, env_kwargs, spec.test_seeds)
                if spec.final_seeds:
                    played += [{"bank": "final", **row} for row in evaluate(policy, env_kwargs, spec.final_seeds)]
            info = {"run_seed": seed, "block": 0, "learning_episodes": 0, "learning_steps": 0}
            for row in played:
                yield {"kind": "test", **info, **row}

    return run


def _sb3(algo: str) -> Runner:
    def run(spec: RunSpec, models: Path | None = None) -> Rows:
        from baselines.sb3_agents import train_and_evaluate
        from baselines.sb3_configs import CONFIGS

        config = CONFIGS[algo](gamma=spec.gamma, **dict(spec.options))
        # budget="steps": tests at exact multiples of block_steps, like the thesis learners'.
        blocks = ({"block_steps": spec.block_steps} if spec.budget == "steps"
                  else {"eval_every_episodes": spec.block_episodes})
        for seed in spec.seeds:
            trace = spec.test_seeds[0] if seed == spec.seeds[0] and spec.test_seeds else None
            save = logs = None
            if models is not None:  # the model, and SB3's CSV and TensorBoard logs beside it
                Path(models).mkdir(parents=True, exist_ok=True)
                save = model_file(models, spec.agent, seed)
                logs = Path(models) / f"seed{seed}_logs"
            # A warm-started learner is also tested before it learns (block 0: the clone's own play).
            yield from train_and_evaluate(
                config, spec.env_kwargs, spec.test_seeds, seed, spec.timesteps, trace_seed=trace,
                final_seeds=spec.final_seeds, save_path=save, log_dir=logs,
                eval_at_start=bool(getattr(config, "warm_start_steps", 0)), **blocks,
            )

    return run


def _thesis_options() -> tuple[type, tuple[str, ...]]:
    from thesis_agents.config import AgentConfig

    return AgentConfig, ("learner", "gamma")


def _sb3_options(algo: str) -> Callable[[], tuple[type, tuple[str, ...]]]:
    def options() -> tuple[type, tuple[str, ...]]:
        from baselines.sb3_configs import CONFIGS  # dataclasses only: no torch

        return CONFIGS[algo], ("gamma",)

    return options


def _reference_options(name: str) -> Callable[[], tuple[type | None, tuple[str, ...]]]:
    def options() -> tuple[type | None, tuple[str, ...]]:
        from baselines.reference_stats import _CONFIGS

        return _CONFIGS[name][1], ()  # random's seed is the run seed: not an option

    return options


def _no_learning(name: str) -> AgentSpec:
    # The deterministic policies play the bank once for all run seeds of a setting (one job).
    return AgentSpec(_reference(name), learns=False, default_representation="belief_state",
                     fixed_representation=True, batches_seeds=name != "random", options=_reference_options(name))


AGENTS: dict[str, AgentSpec] = {
    "linear_q": AgentSpec(_thesis("linear"), batches_seeds=True, options=_thesis_options),
    "tabular_q": AgentSpec(
        _thesis("tabular"), accepts=lambda r: r.startswith("bins_"), default_representation="bins_2",
        batches_seeds=True, options=_thesis_options,
    ),
    **{algo: AgentSpec(_sb3(algo), accepts=_not_binned, options=_sb3_options(algo)) for algo in SB3_LEARNERS},
    **{agent: AgentSpec(_sb3(algo), accepts=_not_binned, options=_sb3_options(algo), defaults=tuple(options.items()))
       for agent, (algo, options) in VARIANTS.items()},
    **{name: _no_learning(name) for name in ("random", "report_at_once", "wait", "seek", "centre", "infotaxis")},
    **{agent: _no_learning(name) for agent, name in TUNED_REFERENCES.items()},
}
"""Agent name -> `AgentSpec`: the thesis learners, the SB3 learners and the reference policies."""
