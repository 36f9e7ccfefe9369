"""Training: ``python -m copl_jax.train env=hunting`` (Hydra config groups under copl_jax/conf/). See docs/trainer.md.

    from copl_jax.train import Trainer, run_config
    trainer = Trainer(run_config(["env=hunt_cow", "num_envs=8"]))
    runner = trainer.init_seeds()
    runner, metrics = trainer.chunk(runner)
"""

from copl_jax.train.config import RunConfig, compose, run_config
from copl_jax.train.program import RunnerState, Trainer

__all__ = ["RunConfig", "RunnerState", "Trainer", "compose", "run_config"]
