"""leak_env: the thesis's leak-detection POMDP as an exact, fast Gymnasium environment.

``gymnasium.make("LeakDetection-v0", rows=5, cols=5, scenario="corr_corr",
representation="ego_2")`` builds one env; ``gymnasium.make_vec("LeakDetection-v0",
num_envs=B, ...)`` the native batched vector env. `soft_evidence` and `leak_belief` expose
the inference so anyone can check it.
"""

from gymnasium.envs.registration import register, registry

from leak_env.core import leak_belief, soft_evidence, soft_evidence_per_step
from leak_env.env import ACTION_NAMES, LeakDetectionEnv
from leak_env.model import NATURE, SCENARIOS, ModelParams, SensorModel
from leak_env.representations import (
    REPRESENTATION_NAMES,
    make_representation,
    representation_size,
    table_entries_bound,
)
from leak_env.vector import LeakDetectionVectorEnv

ENV_ID = "LeakDetection-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="leak_env.env:LeakDetectionEnv",
        vector_entry_point="leak_env.vector:LeakDetectionVectorEnv",
    )

__all__ = [
    "ACTION_NAMES",
    "ENV_ID",
    "NATURE",
    "REPRESENTATION_NAMES",
    "SCENARIOS",
    "LeakDetectionEnv",
    "LeakDetectionVectorEnv",
    "ModelParams",
    "SensorModel",
    "leak_belief",
    "make_representation",
    "representation_size",
    "soft_evidence",
    "soft_evidence_per_step",
    "table_entries_bound",
]
