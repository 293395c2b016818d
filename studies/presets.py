"""Named studies: ``python -m studies run <preset>``.

A preset is one or more `StudyConfig` parts (a part is one product of factors; the thesis's
experiments are unions of products, e.g. Set A 7.1 tries five bin counts on 2x2 but two on
3x3). Each part has its own folder ``results/<part name>/``.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Mapping

from studies.config import StudyConfig

TEN_SEEDS = tuple(range(10))
THESIS_GAMMAS = (0.99, 1.0)  # the thesis's discount, and the undiscounted objective it tests (SPEC 9)
REFERENCE = ("report_at_once", "seek", "centre", "infotaxis")
TUNED_GRIDS = ((3, 3), (5, 5))
"""Grids with tuned DQN and PPO configs in baselines/configs/ (`compare_tuned`), and tuned large-batch PPO
ones under reading B (`compare_step_tuned`)."""
SET_AB = dict(learning_episodes=50_000, block_episodes=5_000, test_episodes=100, max_steps=1000)
SET_C = dict(learning_episodes=100_000, block_episodes=10_000, test_episodes=100, max_steps=2500)


def _thesis(name: str, grid: tuple[int, int], reps: tuple[str, ...], **kw) -> StudyConfig:
    agents = tuple(sorted({"tabular_q" if r.startswith("bins_") else "linear_q" for r in reps}))
    budget = SET_C if grid == (10, 10) else SET_AB
    return StudyConfig(name=name, agents=agents, representations=reps, grids=(grid,),
                       gammas=THESIS_GAMMAS, seeds=TEN_SEEDS, **{**budget, **kw})


def _presets() -> dict[str, list[StudyConfig] | Callable[[], list[StudyConfig]]]:
    p: dict[str, list[StudyConfig] | Callable[[], list[StudyConfig]]] = {}
    p["smoke"] = [StudyConfig(
        name="smoke", agents=("linear_q", "tabular_q", "report_at_once", "seek"),
        representations=("ego_0", "bins_2"), grids=((2, 2), (3, 3)), seeds=(0, 1),
        learning_episodes=200, block_episodes=100, test_episodes=20, max_steps=100,
    )]
    p["quick"] = [
        StudyConfig(
            name="quick_thesis", agents=("linear_q", *REFERENCE), representations=("ego_0", "ego_1", "ego_2"),
            grids=((3, 3), (5, 5)), seeds=(0, 1, 2), learning_episodes=3_000, block_episodes=1_000,
            test_episodes=200, max_steps=1000,
        ),
        StudyConfig(
            name="quick_sb3", agents=("dqn", "ppo", *REFERENCE), representations=("prob",),
            grids=((3, 3), (5, 5)), seeds=(0, 1), timesteps=30_000, block_episodes=1_000,
            test_episodes=200, max_steps=1000,
        ),
    ]
    p["thesis_a1"] = [
        _thesis("thesis_a1_2x2", (2, 2), ("bins_2", "bins_3", "bins_4", "bins_5", "bins_10")),
        _thesis("thesis_a1_3x3", (3, 3), ("bins_2", "bins_3")),
    ]
    continuous = ("prob", "entropy", "ego_full", "ego_0", "ego_1")
    p["thesis_a2"] = [
        _thesis("thesis_a2_2x2", (2, 2), ("bins_10", *continuous)),
        _thesis("thesis_a2_3x3", (3, 3), ("bins_3", *continuous)),
    ]
    p["thesis_b"] = [
        _thesis("thesis_b_reps", (5, 5), ("ego_full", "ego_2", "ego_1", "ego_0")),
        _thesis("thesis_b_models", (5, 5), ("ego_2", "ego_1"), scenarios=(
            "corr_corr", "corr_soft", "corr_hard", "wrong_corr", "wrong_soft", "wrong_hard")),
    ]
    p["thesis_c"] = [_thesis("thesis_c", (10, 10), ("ego_5", "ego_2", "ego_1"))]
    p["thesis"] = p["thesis_a1"] + p["thesis_a2"] + p["thesis_b"] + p["thesis_c"]
    # The same experiments under reading B of Mother Nature (SPEC.md section 2), folders thesis_step_*.
    for part in ("a1", "a2", "b", "c"):
        p[f"thesis_step_{part}"] = [c.replace(name=c.name.replace("thesis_", "thesis_step_", 1), latents="step")
                                    for c in p[f"thesis_{part}"]]
    p["thesis_step"] = p["thesis_step_a1"] + p["thesis_step_a2"] + p["thesis_step_b"] + p["thesis_step_c"]
    # The non-learning policies on every thesis grid under both readings, on a 1,000-episode bank:
    # the context of the thesis tables (results/README.md).
    p["references"] = [
        StudyConfig(name=f"references_{latents}", agents=("random", "report_at_once", "wait", "seek", "centre"),
                    grids=((2, 2), (3, 3), (5, 5), (10, 10)), seeds=(0,), test_episodes=1000, max_steps=1000,
                    latents=latents)
        for latents in ("episode", "step")
    ]
    # Beyond the thesis: the linear learner's failure on 2x2 and 3x3 ego_0 under both readings and
    # both gammas, with one change each to the thesis protocol (SPEC.md section 9; the protocol's
    # own numbers are thesis_a2_* and thesis_step_a2_*): a 30-step deadline on the learning
    # episodes, double Q-learning, or the evidence feature log2(1 + t) / log2(1 + max_steps)
    # (representation ego_0+t): variant -> (linear Q's options, representation).
    variants = {"deadline": ({"learning_max_steps": 30}, "ego_0"), "double_q": ({"double_q": True}, "ego_0"),
                "evidence": ({}, "ego_0+t")}
    p["ablation"] = [
        StudyConfig(name=f"ablation_{variant}_{latents}", agents=("linear_q",), representations=(rep,),
                    grids=((2, 2), (3, 3)), gammas=THESIS_GAMMAS, seeds=TEN_SEEDS, latents=latents,
                    agent_options={"linear_q": options} if options else {}, **SET_AB)
        for variant, (options, rep) in variants.items() for latents in ("episode", "step")
    ]
    # Every learner gets the same env-step budget (rows record its episodes too), is tested at the
    # same env steps and, after its last block, on a final bank of 1,000 episodes (the ranking
    # tables' bank), and optimises the undiscounted return the test measures (gamma = 1).
    # The SB3 learners learn on 16 envs (DQN/QR-DQN: one gradient step per 16 env steps, which
    # their cost per step on 2 cores allows) and end learning episodes at a deadline that grows
    # with the grid (`sb3_deadline`; a 30-step one binds on 10x10, where seek-and-sense takes 31
    # steps on average). "compare" is what fits 2 hours on a 2-core machine: DQN and PPO, the
    # correct sensor model and a wrong one; "compare_full" adds QR-DQN, recurrent PPO (200 env
    # steps/s on 2 cores) and the soft DPN (corr_soft), for Ray (results/README.md).
    best_rep = {(3, 3): "ego_0", (5, 5): "ego_2", (10, 10): "ego_5"}  # thesis Sections 7.2-7.4
    sb3_16 = {"n_envs": 16, "train_freq": 1, "gradient_steps": 1}

    def compare(prefix: str, learners: tuple[str, ...], timesteps: int, block_steps: int,
                scenarios: tuple[str, ...], tuned: bool = False, linear_q: bool = True,
                grids: tuple[tuple[int, int], ...] = tuple(best_rep),
                representation: str | None = None, suffix: str = "") -> list[StudyConfig]:
        parts = []
        for g, rep in best_rep.items():
            if g not in grids:
                continue
            rep = representation or rep + suffix
            deadline = {"train_max_steps": sb3_deadline(*g)}
            options = {} if tuned else {a: {**(sb3_16 if a in ("dqn", "qrdqn") else {}), **deadline}
                                        for a in learners}
            parts.append(StudyConfig(
                name=f"{prefix}_{g[0]}x{g[1]}", agents=(*(("linear_q",) if linear_q else ()), *learners, *REFERENCE),
                representations=(rep,), grids=(g,), scenarios=scenarios,
                gammas=(1.0,), seeds=tuple(range(5)), budget="steps", timesteps=timesteps, block_steps=block_steps,
                test_episodes=200, final_test_episodes=1000, max_steps=1000, agent_options=options,
                keep_models=True, tuned_configs=tuned,
            ))
        return parts

    p["compare"] = compare("compare", ("dqn", "ppo"), 256_000, 25_600, ("corr_corr", "wrong_corr"))
    p["compare_full"] = compare("compare_full", ("dqn", "ppo", "recurrent_ppo", "qrdqn"), 256_000, 25_600,
                                ("corr_corr", "corr_soft", "wrong_corr"))
    # "compare" with the Optuna-tuned DQN and PPO of baselines/configs/ (tuned on corr_corr from
    # compare's settings: the commands are in baselines/configs/README.md), on the grids and the
    # sensor model they were tuned for; linear Q is left out (it is not tuned: its rows would be
    # compare's).
    # Built when first asked for (`_Presets`): its configs read baselines/configs/ and refuse a
    # missing or mismatched file, which then fails this preset alone, not every other one.
    p["compare_tuned"] = lambda: compare("compare_tuned", ("dqn", "ppo"), 256_000, 25_600, ("corr_corr",),
                                         tuned=True, linear_q=False, grids=TUNED_GRIDS)
    # compare_full's first addition that fits one sitting on 2 cores: QR-DQN (compare's DQN settings)
    # beside the reference policies, on compare's grids under the correct sensor model. Its rows
    # pair with compare's on the same banks (results/README.md).
    p["compare_qrdqn"] = compare("compare_qrdqn", ("qrdqn",), 256_000, 25_600, ("corr_corr",), linear_q=False)
    # The second: compare's learners and QR-DQN under the soft DPN (corr_soft). With compare and
    # compare_qrdqn it is compare_full less RecurrentPPO and QR-DQN under wrong_corr.
    p["compare_soft"] = compare("compare_soft", ("dqn", "ppo", "qrdqn"), 256_000, 25_600, ("corr_soft",))
    # The third: RecurrentPPO (its defaults, 16 envs) under the correct sensor model on the three
    # grids (about 530 s of learning a run at its 481 env steps/s on 2 cores, 3x3).
    p["compare_rppo"] = compare("compare_rppo", ("recurrent_ppo",), 256_000, 25_600, ("corr_corr",), linear_q=False)
    # The fourth: QR-DQN under the wrong sensor model, beside compare's DQN and PPO there (compare's
    # wrong_corr rows pair with these on the same banks).
    p["compare_wrong_qrdqn"] = compare("compare_wrong_qrdqn", ("qrdqn",), 256_000, 25_600, ("wrong_corr",),
                                       linear_q=False)
    # The fifth: RecurrentPPO under the soft DPN and the wrong sensor model (about 550 s a run on
    # 3x3 and 5x5, 1,000-1,300 s on 10x10). Its 10x10 part was added a sitting after the others;
    # their configs did not change, so the harness kept their finished runs.
    p["compare_rppo_models"] = compare("compare_rppo_models", ("recurrent_ppo",), 256_000, 25_600,
                                       ("corr_soft", "wrong_corr"), linear_q=False)
    # Beyond the thesis: compare's DQN and PPO on the reference policies' observation (`belief_state`:
    # position, belief, soft-evidence log-odds and MEMS counts of every cell), which carries the
    # stopping evidence seek-and-sense reads and the egocentric entropy features show only in part
    # (results/README.md, "Imitation"), on the grids of the section 3 goal.
    p["compare_belief"] = compare("compare_belief", ("dqn", "ppo"), 256_000, 25_600, ("corr_corr",),
                                  linear_q=False, grids=((3, 3), (5, 5)), representation="belief_state")
    # Beyond the thesis: the same, on compare's egocentric features followed by the stopping
    # evidence at the belief's argmax (`ego_0+argmax`, `ego_2+argmax`: the largest belief, the
    # offset to its cell, that cell's MEMS readings), the five numbers seek-and-sense acts on, in
    # a fixed place of the vector (`leak_env.representations.WithArgmax`).
    p["compare_argmax"] = compare("compare_argmax", ("dqn", "ppo"), 256_000, 25_600, ("corr_corr",),
                                  linear_q=False, grids=((3, 3), (5, 5)), suffix="+argmax")
    # Beyond the thesis: PPO started from a clone of seek-and-sense on that observation (``ppo_bc``:
    # 64,000 env steps of seek's play and DAgger rounds fit its policy and value nets, then the same
    # 256,000 env steps of PPO as ``ppo``, `studies.agents.WARM_STARTED`), beside ``ppo`` itself on
    # the same banks: what reinforcement learning keeps of, or adds to, a policy that starts where
    # the best reference is. Its 10x10 part (ego_5+argmax) was added after the others had run; their
    # configs did not change, so the harness kept their finished runs.
    p["compare_bc"] = compare("compare_bc", ("ppo", "ppo_bc"), 256_000, 25_600, ("corr_corr",),
                              linear_q=False, suffix="+argmax")
    # Reading B (SPEC.md section 2), where a policy can beat seek by far more than under reading A:
    # the reference policies untuned and tuned for their setting (baselines/configs/references/,
    # `studies.agents.TUNED_REFERENCES`) on the thesis's grids under the correct and a wrong sensor
    # model, on 1,000 episodes, under both readings: the references of compare_step.
    tuned_refs = ("report_at_once", "seek", "seek_tuned", "centre_tuned", "wait_tuned")
    # Built when first asked for (`_Presets`, as compare_tuned): a missing tuned file fails this preset alone.
    p["references_tuned"] = lambda: [
        StudyConfig(name=f"references_tuned_{latents}", agents=tuned_refs, grids=tuple(best_rep),
                    scenarios=("corr_corr", "wrong_corr"), seeds=(0,), test_episodes=1000, max_steps=1000,
                    latents=latents)
        for latents in ("episode", "step")
    ]
    # The comparison under reading B at scale (results/README.md): PPO on 1,024 envs
    # (`studies.agents.LARGE_BATCH`) for 10,485,760 env steps, tested every 1,048,576, beside the
    # tuned references and the untuned seek, one part per grid. Good policies under B take 28 to 38
    # steps on 3x3 and 5x5 (the tuned seek), so learning episodes end at `step_deadline`, not
    # compare's 30. torch's arithmetic is pinned (`baselines.arithmetic`).
    # Each grid is a preset of its own too (compare_step_3x3 ...), a part that fits one sitting.
    def step_part(g: tuple[int, int], rep: str) -> StudyConfig:
        return StudyConfig(
            name=f"compare_step_{g[0]}x{g[1]}", agents=("ppo_scale", *tuned_refs), representations=(rep,),
            grids=(g,), scenarios=("corr_corr", "wrong_corr"), gammas=(1.0,), seeds=tuple(range(5)),
            budget="steps", timesteps=10_485_760, block_steps=1_048_576, test_episodes=200,
            final_test_episodes=1000, max_steps=1000, latents="step", torch_arithmetic="avx2",
            agent_options={"ppo_scale": {"train_max_steps": step_deadline(*g)}},
        )

    for g, rep in best_rep.items():
        p[f"compare_step_{g[0]}x{g[1]}"] = lambda g=g, rep=rep: [step_part(g, rep)]
    p["compare_step"] = lambda: [step_part(g, rep) for g, rep in best_rep.items()]
    # compare_step with PPO on 1,024 envs tuned under reading B (baselines/configs/ppo_scale_*.json:
    # 30 Optuna trials of 2,097,152 env steps on 3x3 ego_0 and 5x5 ego_2, corr_corr, scored by the
    # expected return on the tuning bank), the tuned file's own learning deadline (50 and 150
    # steps) included; the same banks, references and budget as compare_step_<grid>, so its rows
    # pair with them. No 10x10 file was tuned (issue 32 asked for 3x3 and 5x5).
    def step_tuned(g: tuple[int, int], rep: str) -> StudyConfig:
        return step_part(g, rep).replace(name=f"compare_step_tuned_{g[0]}x{g[1]}", tuned_configs=True,
                                         agent_options={})

    for g in TUNED_GRIDS:
        p[f"compare_step_tuned_{g[0]}x{g[1]}"] = lambda g=g: [step_tuned(g, best_rep[g])]
    p["compare_step_tuned"] = lambda: [step_tuned(g, best_rep[g]) for g in TUNED_GRIDS]
    # compare_step_tuned with the tuned PPO learning on the expected reward (`PPOConfig.train_reward`:
    # a report's reward replaced by its expectation given the readings under Mother Nature's
    # model), everything else the same, so its rows pair with compare_step_tuned_<grid>'s: does
    # the same learner, on a reward of the same expectation and far less variance, close the few
    # points it lacks against the tuned seek?
    def step_expected(g: tuple[int, int], rep: str) -> StudyConfig:
        return step_tuned(g, rep).replace(name=f"compare_step_expected_{g[0]}x{g[1]}",
                                          agent_options={"ppo_scale": {"train_reward": "expected"}})

    for g in TUNED_GRIDS:
        p[f"compare_step_expected_{g[0]}x{g[1]}"] = lambda g=g: [step_expected(g, best_rep[g])]
    p["compare_step_expected"] = lambda: [step_expected(g, best_rep[g]) for g in TUNED_GRIDS]

    # compare_step's other learners, at compare's budget (256,000 env steps, 16 envs) under
    # reading B, on the same banks as compare_step_<grid> (their rows pair across the folders):
    # - compare_step_sb3_<grid>: DQN, QR-DQN, PPO, RecurrentPPO and ppo_bc (warm-started from the
    #   seek tuned for its setting, `studies.agents.WARM_STARTED`, `baselines.imitation.TEACHERS`),
    #   gamma 1, their learning episodes cut at `step_deadline`, beside the tuned references;
    # - compare_step_linear_<grid>: linear Q with the thesis's protocol at its two discounts, on
    #   the grid's representation and with the evidence feature (`+t`), the ablation's best
    #   variant under both readings;
    # - compare_step_deadline_<grid>: linear Q with the 30-step learning deadline, the ablation's
    #   other good variant, gamma 1.
    # On 10x10 (`RPPO_OWN_PART`) RecurrentPPO is a part of its own, compare_step_rppo_10x10: its
    # ten jobs (about 10,000 job-seconds by reading A's) fill a sitting of 3 hours on 2 cores, the
    # other learners' about another (`python -m studies run compare_step_learners_10x10 --part ...`).
    # A part is one product of factors, so the linear Q variants that differ in options or
    # discount are parts of their own rather than agents of the SB3 part. Every part runs the
    # tuned references too (deterministic, seconds), so each learner pairs with them, episode by
    # episode, in its own folder's paired.csv.
    def step_learners(g: tuple[int, int], rep: str) -> list[StudyConfig]:
        deadline = {"train_max_steps": step_deadline(*g)}
        common = dict(grids=(g,), scenarios=("corr_corr", "wrong_corr"), seeds=tuple(range(5)), budget="steps",
                      timesteps=256_000, block_steps=25_600, test_episodes=200, final_test_episodes=1000,
                      max_steps=1000, latents="step")
        sb3 = ("dqn", "qrdqn", "ppo", "recurrent_ppo", "ppo_bc")
        options = {**{a: {**(sb3_16 if a in ("dqn", "qrdqn") else {}), **deadline} for a in sb3},
                   "ppo_bc": {"warm_start_teacher": "seek_tuned", **deadline}}

        def sb3_part(name: str, learners: tuple[str, ...]) -> StudyConfig:
            return StudyConfig(name=f"{name}_{g[0]}x{g[1]}", agents=(*learners, *tuned_refs),
                               representations=(rep,), gammas=(1.0,), torch_arithmetic="avx2",
                               agent_options={a: options[a] for a in learners}, **common)

        own = g in RPPO_OWN_PART
        return [
            sb3_part("compare_step_sb3", tuple(a for a in sb3 if not (own and a == "recurrent_ppo"))),
            *([sb3_part("compare_step_rppo", ("recurrent_ppo",))] if own else []),
            StudyConfig(name=f"compare_step_linear_{g[0]}x{g[1]}", agents=("linear_q", *tuned_refs),
                        representations=(rep, f"{rep}+t"), gammas=THESIS_GAMMAS, **common),
            StudyConfig(name=f"compare_step_deadline_{g[0]}x{g[1]}", agents=("linear_q", *tuned_refs),
                        representations=(rep,), gammas=(1.0,), agent_options={"linear_q": {"learning_max_steps": 30}},
                        **common),
        ]

    for g, rep in best_rep.items():
        p[f"compare_step_learners_{g[0]}x{g[1]}"] = lambda g=g, rep=rep: step_learners(g, rep)
    p["compare_step_learners"] = lambda: [c for g, rep in best_rep.items() for c in step_learners(g, rep)]

    # Reading A at 40 times compare's budget: PPO on 1,024 envs (`ppo_scale`, as compare_step)
    # for 10,485,760 env steps on compare's settings (its representations, corr_corr, 5 seeds,
    # gamma 1, its learning deadline `sb3_deadline`), beside compare's reference policies and the
    # seek tuned for reading A: does compare's plateau at 256,000 env steps hold?
    def scale_part(g: tuple[int, int], rep: str) -> StudyConfig:
        return StudyConfig(
            name=f"compare_scale_{g[0]}x{g[1]}", agents=("ppo_scale", *REFERENCE, "seek_tuned"),
            representations=(rep,), grids=(g,), scenarios=("corr_corr",), gammas=(1.0,), seeds=tuple(range(5)),
            budget="steps", timesteps=10_485_760, block_steps=1_048_576, test_episodes=200,
            final_test_episodes=1000, max_steps=1000, torch_arithmetic="avx2",
            agent_options={"ppo_scale": {"train_max_steps": sb3_deadline(*g)}},
        )

    for g, rep in best_rep.items():
        p[f"compare_scale_{g[0]}x{g[1]}"] = lambda g=g, rep=rep: [scale_part(g, rep)]
    p["compare_scale"] = lambda: [scale_part(g, rep) for g, rep in best_rep.items()]
    return p


RPPO_OWN_PART = ((10, 10),)
"""Grids whose compare_step_learners run RecurrentPPO in a part of its own (``compare_step_rppo_<R>x<C>``)."""


def step_deadline(rows: int, cols: int) -> int:
    """``train_max_steps`` of the SB3 learners under reading B: at least three times the tuned seek's episode.

    The tuned seek-and-sense takes 31 / 37 steps on average on 3x3 / 5x5 under reading B (its
    tuning files, baselines/configs/references/), and longer on 10x10; a learner cut at 30 steps
    could not even copy it. 100 steps up to 5x5, 150 beyond.
    """
    return 100 if rows * cols <= 25 else 150


def sb3_deadline(rows: int, cols: int) -> int:
    """``train_max_steps`` of the SB3 learners in the compare presets: 30 up to 5x5, +30 per 5 more cells of side.

    The information ceiling rises with longer episodes, and seek-and-sense's episodes lengthen with
    the grid (mean 14, 20 and 31 steps on 3x3, 5x5 and 10x10, ``results/references_episode``):
    a deadline at least twice that on 10x10 leaves a learner room to sense longer.
    """
    return 30 * -(-max(rows, cols) // 5)


class _Presets(Mapping[str, list[StudyConfig]]):
    """Preset name -> its parts, in `_presets`'s order; a part list given as a function is built on first access."""

    def __init__(self, parts: dict[str, list[StudyConfig] | Callable[[], list[StudyConfig]]]) -> None:
        self._parts = parts

    def __getitem__(self, name: str) -> list[StudyConfig]:
        parts = self._parts[name]
        if callable(parts):
            parts = self._parts[name] = parts()
        return parts

    def __contains__(self, name: object) -> bool:  # without building: a KeyError inside a builder is not "unknown"
        return name in self._parts

    def __iter__(self) -> Iterator[str]:
        return iter(self._parts)

    def __len__(self) -> int:
        return len(self._parts)


PRESETS: Mapping[str, list[StudyConfig]] = _Presets(_presets())
"""Preset name -> its study parts."""

COMBINED = ("compare", "compare_full", "compare_tuned", "compare_qrdqn", "compare_soft", "compare_rppo",
            "compare_wrong_qrdqn", "compare_rppo_models", "compare_belief",
            "compare_argmax", "compare_bc", "compare_step", "compare_scale")
"""Presets whose parts are also ranked together, in ``results/<preset>/`` (`studies.summary.combine`)."""

ASSEMBLED = {"compare_full_parts": ("compare", "compare_qrdqn", "compare_soft", "compare_wrong_qrdqn", "compare_rppo",
                                    "compare_rppo_models"),
             **{f"compare_step_all_{n}x{n}": (f"compare_step_{n}x{n}", f"compare_step_learners_{n}x{n}")
                for n in (3, 5, 10)},
             "compare_step_all": ("compare_step", "compare_step_learners")}
"""Rankings across the parts of several presets: folder name -> the presets. ``compare_full_parts``
is `compare_full`'s ranking from the presets that ran it a part at a time on 2 cores (their
settings together are compare_full's, a test checks), written by ``python -m studies summarise
results/compare_full_parts`` from their committed folders, without running anything.
``compare_step_all_<R>x<C>`` ranks every learner under reading B on a grid (compare_step's
large-batch PPO and compare_step_learners' own, on the same banks) with the tuned references;
``compare_step_all`` the same over every grid, once each grid's parts are committed."""

ASSEMBLED_RENAMES = {"compare_step_deadline": {"linear_q": "linear_q_deadline30"}}
"""Agents an assembled ranking renames, by part (its name less ``_<R>x<C>``): a part's learner that
another part runs under the same name with other options (linear Q with the 30-step learning
deadline beside the thesis's protocol) is a different agent in the ranking."""


def assembled_parts(name: str) -> list[str]:
    """The study folders (part names) whose ranking `ASSEMBLED` calls ``name``."""
    if name not in ASSEMBLED:
        raise ValueError(f"{name!r} is not an assembled ranking; choose one of {', '.join(ASSEMBLED)}")
    return [part.name for p in ASSEMBLED[name] for part in preset(p)]


def assembled_renames(name: str) -> dict[str, dict[str, str]]:
    """`ASSEMBLED_RENAMES` of the ranking ``name``'s parts: part name -> {agent: its name in the ranking}."""
    study = {part: re.sub(r"_\d+x\d+$", "", part) for part in assembled_parts(name)}
    return {part: ASSEMBLED_RENAMES[s] for part, s in study.items() if s in ASSEMBLED_RENAMES}


def preset(name: str) -> list[StudyConfig]:
    """The parts of a preset; a ValueError names the valid presets."""
    if name not in PRESETS:
        raise ValueError(f"preset {name!r} is unknown; choose one of {', '.join(PRESETS)}")
    return PRESETS[name]
