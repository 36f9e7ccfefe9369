"""The trainer's programs as the benchmarks time them: its rollout and its full update as jitted functions
(stages (d) and (e) of bench_stages.py), and its loop-free pieces for XLA's FLOP count (bench_roofline.py).

``rollout_program``/``train_program`` return (jitted fn, args_fn(i) -> args, env steps per call) for one seed of the
default configuration (hunting, focal reward, shipped grounding model, ppo=default shapes) at ``num_envs`` envs.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from benchmarks.common import round_steps
from copl_jax.train.config import run_config
from copl_jax.train.program import Trainer


def _config(num_envs: int, num_steps: int, grounding_path: str | None = None, overrides: tuple[str, ...] = ()):
    base = ["env=hunting", f"num_envs={num_envs}", f"ppo.num_steps={num_steps}", "progress=false"]
    return run_config(base + ([f"grounding.path={grounding_path}"] if grounding_path else []) + list(overrides))


@functools.lru_cache(maxsize=8)
def _trainer(num_envs: int, num_steps: int, grounding_path: str | None = None,
             overrides: tuple[str, ...] = ()) -> tuple[Trainer, object]:
    trainer = Trainer(_config(num_envs, num_steps, grounding_path, overrides))
    runner = jax.tree.map(lambda x: x[0], trainer.init_seeds())
    return trainer, runner


def rollout_program(num_envs: int, num_steps: int, grounding_path: str | None = None):
    """(d) world + render + grounding + focal reward + policy forward, no update; ``grounding_path``: other
    grounding weights than the shipped ones (a directory for ``load_pretrained``)."""
    steps = round_steps(num_envs, num_steps)
    trainer, runner = _trainer(num_envs, steps, grounding_path)
    fn = jax.jit(lambda r: trainer.rollout(r)[1].reward.sum())
    return fn, lambda i: (runner.replace(key=jax.random.PRNGKey(i)),), num_envs * steps


def train_program(num_envs: int, num_steps: int, grounding_path: str | None = None, overrides: tuple[str, ...] = ()):
    """(e) the full training program: one PPO update (rollout scan + GAE + epochs x minibatches) per call;
    ``overrides``: command-line ``key=value`` changes to the default config (e.g. ``ppo.epochs=4``), to time a
    trade-off beside the default in the same run."""
    steps = round_steps(num_envs, num_steps)  # the default chunk_length and minibatches
    trainer, runner = _trainer(num_envs, steps, grounding_path, tuple(overrides))
    fn = jax.jit(lambda r: trainer.update_one(r)[1]["loss"])
    return fn, lambda i: (runner.replace(key=jax.random.PRNGKey(i)),), num_envs * steps


def flops_programs(num_envs: int = 32, num_steps: int = 120) -> dict:
    """{label: (jitted fn, args, env steps)}: the matmul work of one env step of the default training program, as
    loop-free programs (XLA's cost analysis counts a loop body once, so the scanned program cannot be counted
    whole). FLOPs / env steps of the three add up to the program's per env step, minus the world and renderer
    (loops, no matmuls) and the optimiser (per parameter, not per step)."""
    from copl_jax.train.rollout import ground

    cfg = _config(num_envs, round_steps(num_envs, num_steps))
    trainer = Trainer(cfg)
    runner = trainer.abstract_runner()  # shapes are all a FLOP count needs: nothing runs
    runner = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape[1:], x.dtype), runner)  # one seed
    g, env = trainer.grounder, runner.env
    frames = num_envs + cfg.num_final_slots  # the step's render batch: every env's next frame + final-frame slots
    h, w = cfg.world.image_height, cfg.world.image_width
    rgb = jnp.zeros((frames, h, w, 3), jnp.uint8)
    seg, task = jnp.zeros((frames, h, w), jnp.int32), jnp.zeros((frames,), jnp.int32)
    grounding = jax.jit(lambda g, rgb: ground(g, rgb, seg, task, chunk=frames))
    policy = jax.jit(lambda p, h, x, s: trainer.net.apply(p, h, x, s)[2].sum())

    def surrogate(p, h, x, s):  # every output of the network in the loss, as PPO's is
        _, dist, value = trainer.net.apply(p, h, x, s)
        return (dist.log_prob(x.prev_action).sum() + dist.entropy().sum() + value.sum())

    # PPO visits every sample once per epoch: forward + backward of one step per sample, epochs times
    update = jax.jit(jax.grad(surrogate))
    return {
        "grounding forward (frames per env step incl. final slots)": (grounding, (g, rgb), num_envs),
        "policy forward in the rollout": (policy, (runner.params, env.hidden, env.inputs, env.start), num_envs),
        f"PPO update (forward + backward x {cfg.ppo.epochs} epochs)": (
            update, (runner.params, env.hidden, env.inputs, env.start), num_envs / cfg.ppo.epochs),
    }
