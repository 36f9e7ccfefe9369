"""PPO for the recurrent agent: GAE, the clipped losses, and epochs x minibatches of truncated-BPTT chunks.

A rollout of T steps from B environments is cut into chunks of ``chunk_length`` steps; each chunk restarts the
GRU from the hidden state stored when the rollout passed its first step (the paper's recurrent setting), and
minibatches are drawn over chunks, so every minibatch is a [L, N / M] slab that one ``unroll`` processes.
"""

from __future__ import annotations

import dataclasses

import chex
import jax
import jax.numpy as jnp
import optax
from flax import struct

from copl_jax import cli
from copl_jax.agent.network import ActorCritic, AgentInput, unroll


@dataclasses.dataclass(frozen=True)
class PpoConfig:
    num_envs: int = 32
    num_steps: int = 120  # rollout length per update, a multiple of chunk_length
    epochs: int = 8
    minibatches: int = 4
    chunk_length: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip: float = 0.2
    value_clip: float = 0.2
    entropy_coef: float = 0.005
    value_coef: float = 0.5
    lr: float = 1e-4
    max_grad_norm: float = 10.0
    normalize_advantages: bool = True

    def __post_init__(self):
        # types and ranges first, so a value such as "abc" is named before any arithmetic trips on it
        cli.check_fields(self, PPO_KEYS, prefix="ppo.")
        if self.num_steps % self.chunk_length:
            raise cli.UsageError(f"ppo.num_steps={self.num_steps} is not a multiple of chunk_length="
                                 f"{self.chunk_length}; accepted: a multiple of {self.chunk_length}")
        chunks = self.num_envs * self.num_steps // self.chunk_length
        if chunks % self.minibatches:
            raise cli.UsageError(f"{chunks} chunks (num_envs * num_steps / chunk_length) do not split into "
                                 f"ppo.minibatches={self.minibatches}; accepted: a divisor of {chunks}")


# What each PPO setting accepts (``ppo.KEY=...`` on the command line), checked by ``PpoConfig``.
PPO_KEYS = (
    cli.Key("num_envs", cli.Int(ge=1), help="environments stepped side by side"),
    cli.Key("num_steps", cli.Int(ge=1), help="rollout length per update, a multiple of chunk_length"),
    cli.Key("epochs", cli.Int(ge=1), help="passes over the rollout per update"),
    cli.Key("minibatches", cli.Int(ge=1), help="minibatches per epoch; divides num_envs * num_steps / chunk_length"),
    cli.Key("chunk_length", cli.Int(ge=1), help="truncated-BPTT chunk length"),
    cli.Key("gamma", cli.Float(ge=0, le=1), help="discount"),
    cli.Key("gae_lambda", cli.Float(ge=0, le=1), help="GAE lambda"),
    cli.Key("clip", cli.Float(gt=0), help="PPO ratio clip"),
    cli.Key("value_clip", cli.Float(gt=0), help="value clip"),
    cli.Key("entropy_coef", cli.Float(ge=0), help="entropy bonus weight"),
    cli.Key("value_coef", cli.Float(ge=0), help="value loss weight"),
    cli.Key("lr", cli.Float(gt=0), help="Adam learning rate"),
    cli.Key("max_grad_norm", cli.Float(gt=0), help="global gradient-norm clip"),
    cli.Key("normalize_advantages", cli.Bool(), help="normalise advantages per minibatch"),
)


@struct.dataclass
class Transition:
    """One step of the rollout, [T, B, ...] in the buffer (images are not kept: embeddings and maps are)."""

    inputs: AgentInput
    start: chex.Array  # bool: first step of an episode (the GRU is zeroed before it)
    hidden: chex.Array  # float[H]: the GRU state carried into this step (before the start reset)
    action: chex.Array  # int32[2]
    log_prob: chex.Array
    value: chex.Array
    reward: chex.Array  # env + intrinsic, plus gamma * V(final observation) on a time-limit truncation
    done: chex.Array  # bool: the episode ended at this step (terminated or truncated)


def gae(rewards: chex.Array, values: chex.Array, dones: chex.Array, last_value: chex.Array, gamma: float,
        lam: float) -> tuple[chex.Array, chex.Array]:
    """Generalised advantage estimation over [T, ...]: (advantages, value targets)."""

    def back(carry, xs):
        adv_next, value_next = carry
        r, v, d = xs
        not_done = 1.0 - d.astype(jnp.float32)
        delta = r + gamma * value_next * not_done - v
        adv = delta + gamma * lam * not_done * adv_next
        return (adv, v), adv

    _, adv = jax.lax.scan(back, (jnp.zeros_like(last_value), last_value), (rewards, values, dones), reverse=True)
    return adv, adv + values


def to_chunks(x: chex.Array, chunk_length: int) -> chex.Array:
    """[T, B, ...] -> [L, (T / L) * B, ...]: chunk c = (t // L) * B + b."""
    t, b = x.shape[:2]
    x = x.reshape(t // chunk_length, chunk_length, b, *x.shape[2:])
    x = jnp.swapaxes(x, 0, 1)
    return x.reshape(chunk_length, (t // chunk_length) * b, *x.shape[3:])


def ppo_loss(net: ActorCritic, params, batch: Transition, advantages: chex.Array, targets: chex.Array,
             cfg: PpoConfig):
    """The clipped PPO loss on one minibatch of chunks ([L, N] fields, ``batch.hidden`` [L, N, H])."""
    _, dist, values = unroll(net, params, batch.hidden[0], batch.inputs, batch.start)
    log_prob = dist.log_prob(batch.action)
    ratio = jnp.exp(log_prob - batch.log_prob)
    if cfg.normalize_advantages:
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    policy_loss = -jnp.minimum(ratio * advantages,
                               jnp.clip(ratio, 1.0 - cfg.clip, 1.0 + cfg.clip) * advantages).mean()
    values_clipped = batch.value + jnp.clip(values - batch.value, -cfg.value_clip, cfg.value_clip)
    value_loss = 0.5 * jnp.maximum((values - targets) ** 2, (values_clipped - targets) ** 2).mean()
    entropy = dist.entropy().mean()
    loss = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * entropy
    metrics = {
        "loss": loss, "policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy,
        "approx_kl": ((ratio - 1.0) - jnp.log(ratio)).mean(),
        "clip_fraction": (jnp.abs(ratio - 1.0) > cfg.clip).mean(),
    }
    return loss, metrics


def make_optimizer(cfg: PpoConfig) -> optax.GradientTransformation:
    """Global-norm clipping and Adam, on the parameters flattened into one vector (``optax.flatten``).

    The same arithmetic as per leaf, but XLA:CPU emits one kernel per leaf and per elementwise step of the
    per-leaf form; flat, the PPO update compiles faster and runs as fast (docs/performance.md)."""
    return optax.flatten(optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.lr, eps=1e-5)))


def ppo_update(net: ActorCritic, optimizer: optax.GradientTransformation, params, opt_state, batch: Transition,
               advantages: chex.Array, targets: chex.Array, key: chex.PRNGKey, cfg: PpoConfig):
    """``cfg.epochs`` passes of ``cfg.minibatches`` minibatches over the rollout's chunks.

    batch, advantages, targets: [T, B, ...]. Returns (params, opt_state, mean metrics)."""
    chunks = jax.tree.map(lambda x: to_chunks(x, cfg.chunk_length), (batch, advantages, targets))
    n = chunks[1].shape[1]
    size = n // cfg.minibatches

    def minibatch_step(carry, idx):
        params, opt_state = carry
        mb_batch, mb_adv, mb_targets = jax.tree.map(lambda x: x[:, idx], chunks)
        grads, metrics = jax.grad(lambda p: ppo_loss(net, p, mb_batch, mb_adv, mb_targets, cfg), has_aux=True)(
            params)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        metrics["grad_norm"] = optax.tree_utils.tree_norm(grads)
        return (optax.apply_updates(params, updates), opt_state), metrics

    def epoch(carry, k):
        order = jax.random.permutation(k, n).reshape(cfg.minibatches, size)
        return jax.lax.scan(minibatch_step, carry, order)

    (params, opt_state), metrics = jax.lax.scan(epoch, (params, opt_state), jax.random.split(key, cfg.epochs))
    return params, opt_state, jax.tree.map(jnp.mean, metrics)
