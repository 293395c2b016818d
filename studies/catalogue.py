"""What ``python -m studies list`` prints: each preset's purpose, budget and expected wall time.

Kept apart from `studies.presets`, whose configs import the model (numba, SciPy: seconds), so
that listing answers at once. ``tests/test_cli.py`` checks that every preset is here and
that each budget line is the one `budget_line` computes from the preset's configs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple


class Entry(NamedTuple):
    """One preset's line."""

    description: str
    budget: str
    wall: str
    """Expected wall time on a 2-core machine."""


CATALOGUE: dict[str, Entry] = {
    "smoke": Entry("tiny end-to-end check of every stage (CI)",
                   "2 seeds, 200 learning episodes", "about 20 s"),
    "quick": Entry("a first look: thesis linear Q and DQN/PPO beside the reference policies on 3x3, 5x5",
                   "2-3 seeds, 3,000 learning episodes / 30,000 env steps", "about 1.5 min"),
    "thesis_a1": Entry("thesis Set A 7.1: tabular Q on discretised beliefs, 2x2 and 3x3",
                       "10 seeds, 50,000 learning episodes", "about 4 min"),
    "thesis_a2": Entry("thesis Set A 7.2: continuous representations with linear Q, 2x2 and 3x3",
                       "10 seeds, 50,000 learning episodes", "about 6 min"),
    "thesis_b": Entry("thesis Set B: egocentric views and the six sensor models on 5x5",
                      "10 seeds, 50,000 learning episodes", "about 23 min"),
    "thesis_c": Entry("thesis Set C: egocentric views on 10x10",
                      "10 seeds, 100,000 learning episodes", "about 26 min"),
    "thesis": Entry("all of the thesis's Sets A-C (the parts above) in one pool",
                    "10 seeds, 50,000-100,000 learning episodes", "about 58 min"),
    "thesis_step_a1": Entry("thesis Set A 7.1 under reading B (latents drawn every step)",
                            "10 seeds, 50,000 learning episodes", "about 15 min (1,683 job-seconds measured)"),
    "thesis_step_a2": Entry("thesis Set A 7.2 under reading B (latents drawn every step)",
                            "10 seeds, 50,000 learning episodes", "about 27 min (3,221 job-seconds measured)"),
    "thesis_step_b": Entry("thesis Set B under reading B (latents drawn every step)",
                           "10 seeds, 50,000 learning episodes", "about 1.8 h (12,614 job-seconds measured)"),
    "thesis_step_c": Entry("thesis Set C under reading B (latents drawn every step)",
                           "10 seeds, 100,000 learning episodes",
                           "about 1.3 h on a fast day (8,799 job-seconds measured); over 4 h on a slow one"),
    "thesis_step": Entry("all of Sets A-C under reading B of Mother Nature (latents drawn every step)",
                         "10 seeds, 50,000-100,000 learning episodes",
                         "about 3.7 h (26,317 job-seconds measured, on different days; use --backend ray)"),
    "references": Entry("the non-learning policies on 2x2 to 10x10 under both readings of Mother Nature",
                        "1 seeds, 1,000 test episodes", "a few minutes"),
    "ablation": Entry("beyond the thesis: linear Q, 2x2/3x3 ego_0, with a learning deadline, double Q or the "
                      "evidence feature (ego_0+t), both readings",
                      "10 seeds, 50,000 learning episodes",
                      "about 15 min (2,004 job-seconds measured, part under load)"),
    "compare": Entry("thesis linear Q vs DQN and PPO at an equal env-step budget, 3x3 to 10x10, final bank",
                     "5 seeds, 256,000 env steps", "about 1.7 h (12,157 job-seconds measured)"),
    "compare_full": Entry("compare with QR-DQN, recurrent PPO and corr_soft too (for Ray)",
                          "5 seeds, 256,000 env steps",
                          "about 7.5 h (53,787 job-seconds, its parts measured; use --backend ray)"),
    "compare_tuned": Entry("compare's DQN and PPO with their Optuna-tuned configs (baselines/configs), "
                           "3x3 and 5x5 corr_corr", "5 seeds, 256,000 env steps",
                           "about 26 min (3,067 job-seconds measured)"),
    "compare_qrdqn": Entry("QR-DQN beside the reference policies at compare's settings, 3x3 to 10x10 corr_corr",
                           "5 seeds, 256,000 env steps", "about 22 min (2,522 job-seconds measured)"),
    "compare_soft": Entry("compare's learners and QR-DQN under the soft DPN (corr_soft), 3x3 to 10x10",
                          "5 seeds, 256,000 env steps", "about 42 min (4,746 job-seconds measured)"),
    "compare_rppo": Entry("RecurrentPPO beside the reference policies at compare's settings, 3x3 to 10x10 "
                          "corr_corr", "5 seeds, 256,000 env steps",
                          "about 1.7 h (11,459 job-seconds measured)"),
    "compare_wrong_qrdqn": Entry("QR-DQN beside the reference policies under the wrong sensor model (wrong_corr), "
                                 "3x3 to 10x10", "5 seeds, 256,000 env steps",
                                 "about 15 min (1,649 job-seconds measured)"),
    "compare_rppo_models": Entry("RecurrentPPO beside the reference policies under the soft DPN (corr_soft) and the "
                                 "wrong sensor model (wrong_corr), 3x3 to 10x10", "5 seeds, 256,000 env steps",
                                 "about 3 h (21,254 job-seconds measured, partly beside another study)"),
    "compare_belief": Entry("compare's DQN and PPO on the reference policies' observation (belief_state), "
                            "3x3 and 5x5 corr_corr", "5 seeds, 256,000 env steps",
                            "about 23 min (2,739 job-seconds measured)"),
    "compare_argmax": Entry("compare's DQN and PPO on its egocentric features followed by the stopping evidence "
                            "at the belief's argmax (ego_0+argmax, ego_2+argmax), 3x3 and 5x5 corr_corr",
                            "5 seeds, 256,000 env steps", "about 14 min (1,599 job-seconds measured)"),
    "compare_bc": Entry("PPO started from a clone of seek-and-sense (ppo_bc: 64,000 env steps of demonstrations) "
                        "beside PPO, on the egocentric features with the argmax evidence, 3x3 to 10x10 corr_corr",
                        "5 seeds, 256,000 env steps", "about 28 min (3,362 job-seconds measured)"),
    "references_tuned": Entry("the reference policies untuned and tuned per setting (baselines/configs/references), "
                              "3x3 to 10x10, corr_corr and wrong_corr, both readings",
                              "1 seeds, 1,000 test episodes", "a few minutes"),
    **{f"compare_step_{n}x{n}": Entry(f"compare_step's {n}x{n} part", "5 seeds, 10,485,760 env steps", wall)
       for n, wall in ((3, "about 55 min beside other work (5,369 job-seconds measured)"),
                       (5, "about 67 min beside other work (8,021 job-seconds measured)"),
                       (10, "about 54 min beside other work (6,435 job-seconds measured)"))},
    "compare_step": Entry("under reading B: PPO on 1,024 envs (ppo_scale) beside the tuned reference policies, "
                          "3x3 to 10x10, corr_corr and wrong_corr", "5 seeds, 10,485,760 env steps",
                          "3x3 about 55 min (5,369 job-seconds), 5x5 about 67 min (8,021), 10x10 about 54 min (6,435)"),
    **{f"compare_step_tuned_{n}x{n}": Entry(f"compare_step_tuned's {n}x{n} part", "5 seeds, 10,485,760 env steps",
                                            wall) for n, wall in (
        (3, "about 18 min (2,090 job-seconds measured on an AVX-512 EPYC)"),
        (5, "about 33 min (3,854 job-seconds measured on an AVX-512 EPYC)"))},
    "compare_step_tuned": Entry("under reading B: compare_step with its PPO on 1,024 envs tuned (baselines/configs/"
                                "ppo_scale_*.json), 3x3 and 5x5, corr_corr and wrong_corr",
                                "5 seeds, 10,485,760 env steps", "3x3 about 18 min (2,090 job-seconds), 5x5 about "
                                "33 min (3,854)"),
    **{f"compare_step_expected_{n}x{n}": Entry(f"compare_step_expected's {n}x{n} part",
                                               "5 seeds, 10,485,760 env steps", wall) for n, wall in (
        (3, "about 16 min (1,884 job-seconds measured on an AVX-512 EPYC)"),
        (5, "about 39 min (4,644 job-seconds measured on an AVX-512 EPYC)"))},
    "compare_step_expected": Entry("under reading B: compare_step_tuned with its PPO learning on the expected reward "
                                   "(train_reward), 3x3 and 5x5, corr_corr and wrong_corr",
                                   "5 seeds, 10,485,760 env steps", "3x3 about 16 min (1,884 job-seconds), 5x5 about "
                                   "39 min (4,644)"),
    **{f"compare_step_learners_{n}x{n}": Entry(f"compare_step_learners' {n}x{n} parts" + (
        " (RecurrentPPO a part of its own: run it with --part compare_step_rppo_10x10, the rest in another sitting)"
        if n == 10 else ""), "5 seeds, 256,000 env steps", wall) for n, wall in (
        (3, "about 90 min, RecurrentPPO's jobs most of it (10,296 job-seconds measured)"),
        (5, "about 53 min, RecurrentPPO's jobs most of it (6,300 job-seconds measured on an AVX-512 EPYC)"),
        (10, "two sittings on an AVX-512 EPYC: RecurrentPPO's part about 55 min (6,568 job-seconds measured), "
             "the other three about 51 min (6,100)"))},
    "compare_step_learners": Entry("under reading B: DQN, QR-DQN, PPO, RecurrentPPO, ppo_bc and linear Q (the "
                                   "thesis's protocol at both discounts, with the evidence feature, with the 30-step "
                                   "deadline) at compare's budget beside the tuned references, 3x3 to 10x10, "
                                   "corr_corr and wrong_corr", "5 seeds, 256,000 env steps",
                                   "3x3 about 90 min (10,296 job-seconds), 5x5 about 53 min (6,300); 10x10 about 106 "
                                   "min in two sittings (12,668)"),
    **{f"compare_scale_{n}x{n}": Entry(f"compare_scale's {n}x{n} part", "5 seeds, 10,485,760 env steps", wall)
       for n, wall in ((3, "about 27 min (2,985 job-seconds measured)"),
                       (5, "about 32 min on one worker beside other work (1,942 job-seconds measured)"),
                       (10, "about 21 min (2,175 job-seconds measured)"))},
    "compare_scale": Entry("under reading A: PPO on 1,024 envs (ppo_scale) at 40 times compare's budget beside "
                           "compare's reference policies and the tuned seek, 3x3 to 10x10 corr_corr",
                           "5 seeds, 10,485,760 env steps",
                           "3x3 about 27 min (2,985 job-seconds), 5x5 about 32 min on one worker (1,942), "
                           "10x10 about 21 min (2,175)"),
}
"""Preset -> its entry; wall times from the committed runs' ``meta.json`` and results/README.md."""


def budget_line(parts: Sequence) -> str:
    """``"<seeds> seeds, <budget>"`` of a preset's `studies.config.StudyConfig` parts."""
    seeds = sorted({len(p.seeds) for p in parts})
    from studies.agents import SB3_ALGOS

    thesis, sb3 = ("linear_q", "tabular_q"), tuple(SB3_ALGOS)
    episodes = sorted({p.learning_episodes for p in parts
                       if p.budget == "episodes" and any(a in p.agents for a in thesis)})
    steps = sorted({p.timesteps for p in parts if p.budget == "steps" or any(a in p.agents for a in sb3)})
    budget = []
    if episodes:
        budget.append(f"{episodes[0]:,}" + (f"-{episodes[-1]:,}" if len(episodes) > 1 else "") + " learning episodes")
    if steps:
        budget.append(f"{steps[0]:,}" + (f"-{steps[-1]:,}" if len(steps) > 1 else "") + " env steps")
    if not budget:  # no learner: the test bank is the budget
        tests = sorted({p.test_episodes for p in parts})
        budget.append(f"{tests[0]:,}" + (f"-{tests[-1]:,}" if len(tests) > 1 else "") + " test episodes")
    count = f"{seeds[0]}" + (f"-{seeds[-1]}" if len(seeds) > 1 else "")
    return f"{count} seeds, {' / '.join(budget)}"


def lines() -> list[str]:
    """The listing, one preset a line."""
    width = max(map(len, CATALOGUE))
    return [f"{name:<{width}}  {e.description}; {e.budget}; {e.wall} on 2 cores" for name, e in CATALOGUE.items()]
