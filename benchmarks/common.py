"""Shared timing helpers for the benchmarks: jitted random-policy scans, medians, result files."""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp

RESULTS = Path(__file__).resolve().parent / "results"


def machine() -> str:
    """One line naming the machine the figures came from."""
    dev = jax.devices()[0]
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__} on {dev.platform}"


def _checksum(obs) -> jax.Array:
    """A scalar that depends on every observation leaf, so XLA cannot drop the work that made them."""
    return sum(jnp.sum(leaf.astype(jnp.float32)) for leaf in jax.tree.leaves(obs))


def random_rollout(env, params, num_envs: int, num_steps: int, action_sampler, consume_obs: bool = False):
    """A jitted function (key) -> scalar that runs ``num_steps`` auto-resetting steps of ``num_envs`` envs.

    With ``consume_obs`` every observation feeds the result (pixels must be rendered, as a policy would need)."""

    def run(key):
        keys = jax.random.split(key, num_envs)
        _, state = jax.vmap(env.reset, in_axes=(0, None))(keys, params)

        def body(state, k):
            k_act, k_step = jax.random.split(k)
            actions = action_sampler(jax.random.split(k_act, num_envs))
            obs, state, reward, *_ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(k_step, num_envs), state, actions, params)
            return state, reward.sum() + (_checksum(obs) if consume_obs else 0.0)

        state, rewards = jax.lax.scan(body, state, jax.random.split(key, num_steps))
        return rewards.sum()

    return jax.jit(run)


def interleaved_rates(fns: dict, num_envs: dict | int, num_steps: int, repeats: int = 3) -> dict:
    """Compile every rollout in ``fns``, then time them in turn ``repeats`` times (A B A B ...), so that a busy
    machine slows all of them alike. Returns per label: median env steps/s, every run, first-call seconds."""
    envs = num_envs if isinstance(num_envs, dict) else {label: num_envs for label in fns}
    out = {}
    for label, fn in fns.items():
        t0 = time.perf_counter()
        jax.block_until_ready(fn(jax.random.PRNGKey(0)))
        out[label] = {"first_call_s": time.perf_counter() - t0, "runs": []}
    for r in range(repeats):
        for label, fn in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(jax.random.PRNGKey(r + 1)))
            out[label]["runs"].append(envs[label] * num_steps / (time.perf_counter() - t0))
    for label in fns:
        out[label]["steps_per_s"] = statistics.median(out[label]["runs"])
    return out


def write_results(name: str, payload: dict, markdown: str) -> None:
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / f"{name}.json").write_text(json.dumps(payload, indent=2))
    (RESULTS / f"{name}.md").write_text(markdown)


def uniform_multidiscrete(dims):
    """Action sampler for MultiDiscrete ``dims``: keys[B] -> int32[B, len(dims)]."""

    def sample(keys):
        def one(k):
            ks = jax.random.split(k, len(dims))
            return jnp.stack([jax.random.randint(ks[i], (), 0, d) for i, d in enumerate(dims)])

        return jax.vmap(one)(keys)

    return sample
