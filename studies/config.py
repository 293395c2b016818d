"""A study: a frozen config (agents x representations x grids x scenarios x gammas x seeds).

A study expands into runs (`RunSpec`), one per combination an agent accepts; each run is
one learner (or reference policy) trained and tested on one setting with one seed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from leak_env import SCENARIOS, make_representation
from leak_env.core import MAX_COUNT
from leak_env.model import LATENT_READINGS, READINGS_PER_STEP
from studies.agents import AGENTS, SB3_ALGOS, TUNED_REFERENCES, WARM_STARTED, tuned_options, tuned_reference

BUDGETS = ("episodes", "steps")
"""What a study's learning budget counts (`StudyConfig.budget`)."""
MAX_STEPS = MAX_COUNT // max(READINGS_PER_STEP)
"""The largest ``max_steps``: an episode takes up to 5 readings of a sensor in a cell a step, and
`leak_env.core.soft_evidence` is exact up to `leak_env.core.MAX_COUNT` (2**32) readings."""
MAX_INT64 = 2**63 - 1
"""The largest count or episode seed: the kernels, the NumPy arrays and the CSV columns hold them as int64."""
MAX_SEED = 2**32 - 1
"""The largest run seed: SB3 seeds NumPy's global generator with it, which takes 0..2**32 - 1."""
NAME_LISTS = ("agents", "representations", "scenarios")
"""The list fields that hold names (strings)."""


@dataclass(frozen=True)
class StudyConfig:
    """Everything that defines a study's numbers; serialised to ``config.json`` first."""

    name: str
    """Folder name under ``results/``."""
    agents: tuple[str, ...]
    """Agent names (see ``studies.agents.AGENTS``)."""
    representations: tuple[str, ...] = ("ego_0",)
    """Representations for learners; an agent skips those it cannot use."""
    grids: tuple[tuple[int, int], ...] = ((3, 3),)
    """(rows, cols) of every grid."""
    scenarios: tuple[str, ...] = ("corr_corr",)
    """DPN sensor models (SPEC.md section 3)."""
    gammas: tuple[float, ...] = (1.0,)
    """Discount factors of the learners (every row records its gamma)."""
    seeds: tuple[int, ...] = (0,)
    """Run seeds: one run per seed per combination."""
    learning_episodes: int = 5_000
    """Learning episodes per run (thesis: 50,000 in Sets A/B, 100,000 in Set C)."""
    block_episodes: int = 500
    """Learning episodes between test blocks (thesis: 5,000 / 10,000)."""
    test_episodes: int = 100
    """Test episodes per block, from the shared bank (thesis: 100)."""
    max_steps: int = 1000
    """Abort budget of every episode (thesis: 1000, Set C 2500)."""
    latents: str = "episode"
    """Mother Nature's reading (SPEC.md section 2): ``"episode"`` (A, sensor latents fixed per
    episode) or ``"step"`` (B, drawn afresh every step). Recorded here and in the folder name
    of the presets (``thesis_step_*``), not as a row column."""
    timesteps: int = 100_000
    """Env-step budget of the SB3 learners (their rows record episodes as well); with
    ``budget="steps"``, of every learner."""
    budget: str = "episodes"
    """``"episodes"``: the thesis learners learn ``learning_episodes`` episodes (the thesis's
    protocol) and the SB3 learners ``timesteps`` env steps. ``"steps"``: every learner learns
    ``timesteps`` env steps (an equal budget), the thesis learners testing every
    ``block_steps`` steps and cutting the episode running when the budget ends."""
    block_steps: int = 25_000
    """Learning env steps between the thesis learners' test blocks with ``budget="steps"``."""
    test_bank_start: int = 1_000_000
    """Seed of the first test-bank episode; the bank is ``range(start, start + test_episodes)``,
    disjoint from every learner's learning seeds."""
    agent_options: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Per agent, keyword overrides of its config (e.g. ``{"linear_q": {"alpha": 0.005}}``)."""
    final_test_episodes: int = 0
    """If positive, after its last test block every agent (learners and reference policies)
    plays a final bank of this many test episodes (seeds from ``test_bank_start``; it holds the
    block bank), and the ranking tables (``summary.csv``, ``paired.csv``, ``aggregate.csv``)
    use it; the curves keep ``test_episodes`` per block. 0: the tables use the last block."""
    tuned_configs: bool = False
    """The SB3 learners start from their tuned config for each grid and representation,
    ``baselines/configs/<algo>_<R>x<C>_<rep>.json`` (written by ``python -m baselines.tune``,
    tuned on one sensor model and used for all), and ``agent_options`` override it; every run
    records the merged options, so editing a tuned file gives its runs new ids (they re-run). A
    missing file, or one whose recorded ``env_kwargs`` name another grid or representation, is
    an error. False: the defaults of `baselines.sb3_configs` and ``agent_options``."""
    torch_arithmetic: str = "default"
    """How the SB3 learners' torch computes on the CPU (`baselines.arithmetic`): ``"default"``
    (nothing pinned; every study committed before this field) or ``"avx2"`` (MKL's AVX2 code
    path and ATen's AVX2 kernels, pinned in each worker before torch loads, so more CPU types
    give the same bytes). SB3 runs record it and their ids change with it; other agents ignore it."""
    keep_models: bool = False
    """Save every learner's trained model under ``<study>/models/<run id>/`` (SB3 ``.zip`` with
    SB3's CSV and TensorBoard logs in ``seed<N>_logs/``, thesis learners ``.npz``, per run seed;
    not committed) for ``python -m studies evaluate``. Changes no row."""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or self.name in ("", ".", "..") or any(c in self.name for c in "/\\\0"):
            raise ValueError(f"name must be a folder name (no /, not . or ..); got {self.name!r}")
        for field_name in ("agents", "representations", "grids", "scenarios", "gammas", "seeds"):
            value = getattr(self, field_name)
            if not _is_list(value) or not value:
                raise ValueError(f"{field_name} must be a non-empty list; got {value!r}")
            object.__setattr__(self, field_name, tuple(value))
        for field_name in NAME_LISTS:  # checked before any lookup: a list in a list is unhashable
            bad = [v for v in getattr(self, field_name) if not isinstance(v, str)]
            if bad:
                raise ValueError(f"{field_name} must be a list of names (strings); got {bad[0]!r} in it")
        for rows_cols in self.grids:
            if not _is_list(rows_cols) or len(rows_cols) != 2 or not all(_is_int(v, 1) for v in rows_cols):
                raise ValueError(f"grids must hold [rows, cols] pairs of integers >= 1; got "
                                 f"{list(rows_cols) if _is_list(rows_cols) else rows_cols!r}")
        object.__setattr__(self, "grids", tuple(tuple(v) for v in self.grids))
        if not all(_is_int(s, 0, MAX_SEED) for s in self.seeds):
            raise ValueError(f"seeds must be integers in [0, 2**32 - 1] (SB3 seeds NumPy's global generator with "
                             f"the run seed); got {list(self.seeds)!r}")
        if any(isinstance(g, bool) or not isinstance(g, (int, float)) or not 0.0 <= g <= 1.0 for g in self.gammas):
            raise ValueError(f"gammas must be numbers in [0, 1]; got {list(self.gammas)!r}")
        for field_name in ("agents", "representations", "grids", "scenarios", "gammas", "seeds"):
            _distinct(field_name, getattr(self, field_name))
        unknown = [a for a in self.agents if a not in AGENTS]
        if unknown:
            raise ValueError(f"agent(s) {unknown} unknown; choose from {', '.join(AGENTS)}")
        if not isinstance(self.agent_options, dict):
            raise ValueError(f"agent_options must map agent names to options; got {self.agent_options!r}")
        for name, options in self.agent_options.items():
            if name not in self.agents:
                raise ValueError(f"agent_options names {name!r}, which is not among agents {self.agents}")
            AGENTS[name].check_options(name, options)
        for rows, cols in self.grids:
            for rep in self.representations:
                make_representation(rep, rows, cols, self.max_steps)  # raises a ValueError naming the problem
        bad = [s for s in self.scenarios if s not in SCENARIOS]
        if bad:
            raise ValueError(f"scenario(s) {bad} unknown; choose from {', '.join(SCENARIOS)}")
        if self.latents not in LATENT_READINGS:
            raise ValueError(f"latents must be one of {', '.join(LATENT_READINGS)}; got {self.latents!r}")
        if self.budget not in BUDGETS:
            raise ValueError(f"budget must be one of {', '.join(BUDGETS)}; got {self.budget!r}")
        for field_name in ("learning_episodes", "block_episodes", "test_episodes", "timesteps", "block_steps"):
            value = getattr(self, field_name)
            if not _is_int(value, 0 if field_name == "learning_episodes" else 1, MAX_INT64):
                raise ValueError(f"{field_name} must be a positive integer of at most 2**63 - 1 (an int64); "
                                 f"got {value!r}")
        if not _is_int(self.max_steps, 1, MAX_STEPS):
            raise ValueError(f"max_steps must be an integer in [1, {MAX_STEPS:,}] (an episode takes up to 5 readings "
                             f"a step, and soft_evidence takes at most 2**32 readings of a sensor in a cell); "
                             f"got {self.max_steps!r}")
        if not _is_int(self.final_test_episodes, 0, MAX_INT64):
            raise ValueError(f"final_test_episodes must be an integer >= 0 (0: none) of at most 2**63 - 1 (an int64); "
                             f"got {self.final_test_episodes!r}")
        bank = max(self.test_episodes, self.final_test_episodes)
        if not _is_int(self.test_bank_start, 0, MAX_INT64 - bank + 1):
            raise ValueError(f"test_bank_start must be an integer >= 0 whose bank of {bank} episode seeds ends at "
                             f"most at 2**63 - 1 (an int64); got {self.test_bank_start!r}")
        if not isinstance(self.torch_arithmetic, str):
            raise ValueError(f"torch_arithmetic must be a name (a string); got {self.torch_arithmetic!r}")
        from baselines.arithmetic import check_mode  # no torch

        check_mode(self.torch_arithmetic)
        if not isinstance(self.keep_models, bool):
            raise ValueError(f"keep_models must be true or false; got {self.keep_models!r}")
        if not isinstance(self.tuned_configs, bool):
            raise ValueError(f"tuned_configs must be true or false; got {self.tuned_configs!r}")
        if self.tuned_configs or any(a in TUNED_REFERENCES for a in self.agents):
            for spec in self.runs():  # a missing tuned file, or a tuned value out of range, names itself
                AGENTS[spec.agent].check_options(spec.agent, dict(spec.options))
        self._check_warm_start_seeds()

    def _check_warm_start_seeds(self) -> None:
        # A warm start's demonstrations are numbered by run seed (`baselines.imitation.MAX_RUN_SEED`):
        # say so before any job runs, not when the job with a larger seed starts. The runs' options
        # are the agent's defaults, the tuned file's and agent_options merged.
        from baselines.imitation import MAX_RUN_SEED

        too_big = [s for s in self.seeds if s > MAX_RUN_SEED]
        if not too_big:
            return
        for spec in self.runs():
            if dict(spec.options).get("warm_start_teacher"):
                raise ValueError(f"seeds {too_big} are too large for {spec.agent}, which starts from a teacher's "
                                 f"demonstrations: its run seeds must be 0..{MAX_RUN_SEED}")

    def to_json(self) -> str:
        """Canonical JSON (sorted keys), the bytes written to ``config.json``."""
        return json.dumps(dataclasses.asdict(self), sort_keys=True, indent=2) + "\n"

    @classmethod
    def from_json(cls, text: str) -> StudyConfig:
        """Inverse of `to_json`; a ValueError says what is wrong with the text."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise ValueError(f"not valid JSON ({err})") from None
        return cls.from_dict(data)

    @classmethod
    def from_dict(cls, data: Any) -> StudyConfig:
        """A config from a dict of its fields (JSON or TOML); unknown or missing fields are a ValueError."""
        if not isinstance(data, dict):
            raise ValueError(f"a study config is a table of fields; got {type(data).__name__}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise ValueError(f"field(s) {unknown} unknown; a study config has {', '.join(names)}")
        missing = [f.name for f in dataclasses.fields(cls) if f.name not in data
                   and f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
        if missing:
            raise ValueError(f"field(s) {missing} missing")
        return cls(**data)

    def replace(self, **changes: Any) -> StudyConfig:
        """A copy with some fields changed (validated again); an unknown field is a ValueError."""
        names = [f.name for f in dataclasses.fields(self)]
        unknown = sorted(set(changes) - set(names))
        if unknown:
            raise ValueError(f"field(s) {unknown} unknown; a study config has {', '.join(names)}")
        return dataclasses.replace(self, **changes)

    def runs(self) -> list[RunSpec]:
        """Every run of the study, in a fixed order."""
        out = []
        for agent in self.agents:
            spec = AGENTS[agent]
            reps = [r for r in self.representations if spec.accepts(r)] or [spec.default_representation]
            if spec.fixed_representation:
                reps = [spec.default_representation]
            gammas = self.gammas if spec.learns else (None,)
            steps = spec.learns and self.budget == "steps"
            by_episodes = spec.learns and not steps
            for (rows, cols) in self.grids:
                for scenario in self.scenarios:
                    for rep in reps:
                        for gamma in gammas:
                            groups = [self.seeds] if spec.batches_seeds else [(s,) for s in self.seeds]
                            options = dict(spec.defaults)
                            if self.tuned_configs and agent in SB3_ALGOS:
                                # The tuned file over the agent's defaults (a large-batch agent's
                                # were its tuning's base), but a warm-started agent keeps its
                                # teacher and demonstrations; agent_options over both.
                                tuned = tuned_options(agent, rows, cols, rep)
                                options.update({k: v for k, v in tuned.items()
                                                if not (agent in WARM_STARTED and k in options)})
                            options.update(self.agent_options.get(agent, {}))
                            if agent in TUNED_REFERENCES:
                                options = {**tuned_reference(agent, rows, cols, scenario, self.latents), **options}
                            for seeds in groups:
                                out.append(RunSpec(
                                    study=self.name, agent=agent, representation=rep, rows=rows,
                                    cols=cols, scenario=scenario, gamma=gamma, seeds=tuple(seeds),
                                    learning_episodes=self.learning_episodes if by_episodes else 0,
                                    block_episodes=self.block_episodes, test_episodes=self.test_episodes,
                                    max_steps=self.max_steps, test_bank_start=self.test_bank_start,
                                    timesteps=self.timesteps if spec.learns else 0,
                                    budget=self.budget, block_steps=self.block_steps if steps else 0,
                                    latents=self.latents,
                                    options=tuple(sorted((k, _frozen(v)) for k, v in options.items())),
                                    final_test_episodes=self.final_test_episodes,
                                    keep_models=self.keep_models and spec.learns,
                                    torch_arithmetic=self.torch_arithmetic if agent in SB3_ALGOS else "default",
                                ))
        return out


def configs_from_file(path: str | Path) -> list[StudyConfig]:
    """The study parts in a ``.toml`` or ``.json`` file; errors name the file.

    The file holds one config's fields, or a list of them (TOML: ``[[parts]]`` tables; JSON: a
    list or ``{"parts": [...]}``).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ValueError(f"study file {path}: {err.strerror}") from None
    try:
        if path.suffix == ".toml":
            data: Any = tomllib.loads(raw.decode())
        elif path.suffix == ".json":
            data = json.loads(raw)
        else:
            raise ValueError(f"a study file ends in .toml or .json; got {path.name!r}")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not valid {path.suffix[1:].upper()}: {err}") from None
    if isinstance(data, dict) and set(data) == {"parts"}:
        data = data["parts"]
    parts = data if isinstance(data, list) else [data]
    if not parts:
        raise ValueError(f"{path} holds no study")
    configs = []
    for number, part in enumerate(parts):
        where = f"{path}" if len(parts) == 1 else f"{path} part {number}"
        try:
            configs.append(StudyConfig.from_dict(part))
        except (ValueError, TypeError) as err:
            raise ValueError(f"{where}: {err}") from None
    return configs


def _frozen(value: Any) -> Any:
    """An option value a `RunSpec` can hash: lists (JSON's, e.g. ``net_arch``) become tuples."""
    return tuple(_frozen(v) for v in value) if isinstance(value, list | tuple) else value


def _is_int(value: Any, minimum: int, maximum: int = MAX_INT64) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and minimum <= value <= maximum


def _is_list(value: Any) -> bool:
    """A JSON list (or a tuple): not a string or a table, which are iterable too."""
    return isinstance(value, Iterable) and not isinstance(value, (str, bytes, dict))


def _distinct(field_name: str, values: tuple[Any, ...]) -> None:
    """A repeated entry would run (or file) the same jobs twice: ``seeds=[0, 0]`` doubles rows."""
    seen: dict[Any, Any] = {}
    for value in values:
        if value in seen:  # 1 == 1.0, so gammas [1.0, 1] repeat
            raise ValueError(f"{field_name} must not repeat an entry; got {seen[value]!r} and {value!r}")
        seen[value] = value


@dataclass(frozen=True)
class RunSpec:
    """One job: an agent on one setting with one or more run seeds; rows carry every factor.

    Agents that batch runs (the thesis learners' lanes) get all seeds in one job.
    """

    study: str
    agent: str
    representation: str
    rows: int
    cols: int
    scenario: str
    gamma: float | None
    seeds: tuple[int, ...]
    learning_episodes: int
    block_episodes: int
    test_episodes: int
    max_steps: int
    test_bank_start: int
    timesteps: int = 0
    options: tuple[tuple[str, Any], ...] = ()
    budget: str = "episodes"
    block_steps: int = 0
    latents: str = "episode"
    final_test_episodes: int = 0
    keep_models: bool = False
    torch_arithmetic: str = "default"

    @property
    def run_id(self) -> str:
        """A readable, unique file name for the run.

        Fields added after the first studies (``budget``, ``block_steps``, ``latents``,
        ``final_test_episodes``, ``torch_arithmetic``) enter the digest only when they differ from their defaults, so
        older study folders keep their ids; ``keep_models`` changes no row and never enters.
        """
        data = dataclasses.asdict(self)
        del data["keep_models"]
        for name, default in (("budget", "episodes"), ("block_steps", 0), ("latents", "episode"),
                              ("final_test_episodes", 0), ("torch_arithmetic", "default")):
            if data[name] == default:
                del data[name]
        blob = json.dumps(data, sort_keys=True, default=str).encode()
        digest = hashlib.sha1(blob).hexdigest()[:10]
        gamma = "na" if self.gamma is None else f"{self.gamma:g}"
        seeds = f"s{self.seeds[0]}" + (f"-{self.seeds[-1]}" if len(self.seeds) > 1 else "")
        return (f"{self.agent}-{self.representation}-{self.rows}x{self.cols}-{self.scenario}"
                f"-g{gamma}-{seeds}-{digest}")

    @property
    def work(self) -> int:
        """A rough size of the job, for starting the largest first (`studies.harness.largest_first`).

        Runs x cells x env steps, counting a learning or test episode as 100 steps: a guess,
        which only orders the jobs and never changes their rows.
        """
        if self.budget == "steps":
            learning, blocks = self.timesteps, self.timesteps // max(self.block_steps, 1)
        else:
            learning, blocks = 100 * self.learning_episodes, self.learning_episodes // max(self.block_episodes, 1)
        tests = 100 * ((blocks + 1) * self.test_episodes + self.final_test_episodes)
        return len(self.seeds) * self.rows * self.cols * (learning + tests)

    @property
    def env_kwargs(self) -> dict[str, Any]:
        """The env of this run's episodes."""
        return dict(rows=self.rows, cols=self.cols, scenario=self.scenario,
                    representation=self.representation, max_steps=self.max_steps, latents=self.latents)

    @property
    def test_seeds(self) -> list[int]:
        """The shared test bank."""
        return list(range(self.test_bank_start, self.test_bank_start + self.test_episodes))

    @property
    def final_seeds(self) -> list[int]:
        """The final bank (empty without ``final_test_episodes``)."""
        return list(range(self.test_bank_start, self.test_bank_start + self.final_test_episodes))

    def factors(self) -> dict[str, Any]:
        """The columns every row of this job carries (``run_seed`` is set per row)."""
        return dict(study=self.study, agent=self.agent, representation=self.representation,
                    rows=self.rows, cols=self.cols, scenario=self.scenario, gamma=self.gamma)
