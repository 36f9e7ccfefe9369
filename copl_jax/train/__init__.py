"""Training: ``python -m copl_jax.train env=hunting`` (Hydra config groups under copl_jax/conf/). See docs/trainer.md.

    from copl_jax.train import Trainer, run_config
    trainer = Trainer(run_config(["env=hunt_cow", "num_envs=8"]))
    runner = trainer.init_seeds()
    runner, metrics = trainer.chunk(runner)
"""

# Loaded on first use, not on import: ``python -m copl_jax.train`` imports this package before its __main__, which
# must join the other hosts (jax.distributed) before the world's tables are put on a device.
_LAZY = {"RunConfig": "config", "compose": "config", "run_config": "config", "RunnerState": "program",
         "Trainer": "program"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f"copl_jax.train.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'copl_jax.train' has no attribute {name!r}")


__all__ = ["RunConfig", "RunnerState", "Trainer", "compose", "run_config"]
