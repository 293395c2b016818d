"""baselines: non-learning reference policies, the information ceiling, and SB3 learners.

The reference policies are SB3-style predictors on the ``belief_state`` representation, run by
`leak_env.evaluation.evaluate` like every other agent; ``python -m baselines.reference_eval``
measures and tunes them. The SB3 learners' configs are here; their training loop is
`baselines.sb3_agents.train_and_evaluate` (it imports torch). This module imports no torch or
Stable-Baselines3.
"""

from baselines.ceiling import ceiling_estimate, ceiling_return, exact_information_ceiling, information_ceiling
from baselines.reference import (
    CentreConfig,
    CentreThenSense,
    RandomPolicy,
    ReferencePolicy,
    ReportAtOnce,
    SeekAndSense,
    SeekConfig,
    WaitConfig,
    WaitThenReport,
    parse_belief_state,
)
from baselines.reference_infotaxis import BeliefLookahead, Infotaxis, InfotaxisConfig
from baselines.reference_stats import POLICY_NAMES, make_policy
from baselines.sb3_configs import (
    CONFIGS,
    DQNConfig,
    PPOConfig,
    QRDQNConfig,
    RecurrentPPOConfig,
    SB3Config,
    config_from_dict,
    load_config,
)
from leak_env.evaluation import TEST_BANK_START, TUNING_BANK_START

__all__ = [
    "CONFIGS",
    "DQNConfig",
    "PPOConfig",
    "QRDQNConfig",
    "RecurrentPPOConfig",
    "SB3Config",
    "config_from_dict",
    "load_config",
    "POLICY_NAMES",
    "TEST_BANK_START",
    "TUNING_BANK_START",
    "BeliefLookahead",
    "CentreConfig",
    "CentreThenSense",
    "Infotaxis",
    "InfotaxisConfig",
    "RandomPolicy",
    "ReferencePolicy",
    "ReportAtOnce",
    "SeekAndSense",
    "SeekConfig",
    "WaitConfig",
    "WaitThenReport",
    "ceiling_estimate",
    "ceiling_return",
    "exact_information_ceiling",
    "information_ceiling",
    "make_policy",
    "parse_belief_state",
]
