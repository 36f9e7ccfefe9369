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


# benchmarks/bench_stages.py hook (d)
def bench_rollout(num_envs: int, num_steps: int, grounding_path: str | None = None):
    from copl_jax.train.bench import bench_rollout as hook

    return hook(num_envs, num_steps, grounding_path)


# benchmarks/bench_stages.py hook (e)
def bench_train(num_envs: int, num_steps: int, grounding_path: str | None = None, overrides: tuple[str, ...] = ()):
    from copl_jax.train.bench import bench_train as hook

    return hook(num_envs, num_steps, grounding_path, overrides)


def bench_flops():  # benchmarks/bench_roofline.py hook: FLOPs per env step of the training program
    from copl_jax.train.bench import bench_flops as hook

    return hook()


__all__ = ["RunConfig", "RunnerState", "Trainer", "bench_flops", "bench_rollout", "bench_train", "compose",
           "run_config"]
