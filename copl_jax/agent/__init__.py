"""The agent: the COPL / MineAgent recurrent actor-critic and its PPO update. See docs/trainer.md."""

from copl_jax.agent.network import (
    TASK_REPS,
    ActorCritic,
    AgentConfig,
    AgentInput,
    MultiCategorical,
    init_agent,
    unroll,
)
from copl_jax.agent.ppo import PpoConfig, Transition, gae, ppo_loss, ppo_update

__all__ = [
    "TASK_REPS",
    "ActorCritic",
    "AgentConfig",
    "AgentInput",
    "MultiCategorical",
    "PpoConfig",
    "Transition",
    "gae",
    "init_agent",
    "ppo_loss",
    "ppo_update",
    "unroll",
]
