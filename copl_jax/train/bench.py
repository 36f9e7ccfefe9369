"""Hooks for benchmarks/bench_stages.py: the trainer's rollout and its full update as timed, jitted functions.

Each returns (jitted fn, args_fn(i) -> args, env steps per call) for one seed of the default configuration
(hunting, focal reward, shipped grounding model, ppo=default shapes) at ``num_envs`` envs.
"""

from __future__ import annotations

import functools

import jax

from copl_jax.train.config import run_config
from copl_jax.train.program import Trainer


def _round_steps(num_envs: int, num_steps: int, chunk_length: int = 10, minibatches: int = 4) -> int:
    steps = max(chunk_length, -(-num_steps // chunk_length) * chunk_length)
    while (num_envs * steps // chunk_length) % minibatches:
        steps += chunk_length
    return steps


@functools.lru_cache(maxsize=8)
def _trainer(num_envs: int, num_steps: int) -> tuple[Trainer, object]:
    cfg = run_config(["env=hunting", f"num_envs={num_envs}", f"ppo.num_steps={num_steps}", "progress=false"])
    trainer = Trainer(cfg)
    runner = jax.tree.map(lambda x: x[0], trainer.init_seeds())
    return trainer, runner


def bench_rollout(num_envs: int, num_steps: int):
    """(d) world + render + grounding + focal reward + policy forward, no update."""
    steps = _round_steps(num_envs, num_steps)
    trainer, runner = _trainer(num_envs, steps)
    fn = jax.jit(lambda r: trainer.rollout(r)[1].reward.sum())
    return fn, lambda i: (runner.replace(key=jax.random.PRNGKey(i)),), num_envs * steps


def bench_train(num_envs: int, num_steps: int):
    """(e) the full training program: one PPO update (rollout scan + GAE + epochs x minibatches) per call."""
    steps = _round_steps(num_envs, num_steps)
    trainer, runner = _trainer(num_envs, steps)
    fn = jax.jit(lambda r: trainer.update_one(r)[1]["loss"])
    return fn, lambda i: (runner.replace(key=jax.random.PRNGKey(i)),), num_envs * steps
