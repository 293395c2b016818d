"""thesis_agents: the thesis's tabular and linear Q-learners and its train/test protocol.

`run_lanes` runs independent learners (one per run seed) in lock-step lanes over
`leak_env`'s batched core and yields long-form rows; the learned policies are SB3-style
predictors (`LinearQAgent`, `TabularQAgent`) evaluated by `leak_env.evaluation.evaluate`.
``python -m thesis_agents run ...`` is the command line.
"""

from thesis_agents.config import SET_A, SET_C, TEST_BANK_START, AgentConfig, Protocol
from thesis_agents.linear import LinearQ, LinearQAgent
from thesis_agents.policy import epsilon_greedy
from thesis_agents.runner import lane_streams, run, run_lanes
from thesis_agents.tabular import TabularQ, TabularQAgent

__all__ = [
    "SET_A",
    "SET_C",
    "TEST_BANK_START",
    "AgentConfig",
    "LinearQ",
    "LinearQAgent",
    "Protocol",
    "TabularQ",
    "TabularQAgent",
    "epsilon_greedy",
    "lane_streams",
    "run",
    "run_lanes",
]
