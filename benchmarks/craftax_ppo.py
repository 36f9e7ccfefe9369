"""A pixel PPO trainer on Craftax-Classic-Pixels in PureJaxRL's shape: the yardstick for copl_jax's training program.

Craftax's random-policy steps say how fast its environment is; this says how fast a whole trainer built on it is,
so stage (e) of bench_stages.py (copl_jax's training program) can be compared with a trainer, not an environment.
The shape follows PureJaxRL's PPO as Craftax's own baselines run it on pixels (written here from that description,
not from their code):

- ``num_envs`` auto-resetting Craftax-Classic-Pixels envs (63 x 63 x 3 observations), ``jax.vmap``-ped: the same
  environment as the random-policy baseline (Craftax's baselines default to "optimistic" resets instead, one new
  world per 16 envs a step, which is cheaper than auto-reset's one per env);
- the network: conv 16 filters 8 x 8 stride 4, conv 32 filters 4 x 4 stride 2 (ReLU, "same" padding: 16 x 16,
  then 8 x 8 x 32 = 2,048 features), flattened and shared by two heads, each a dense 512 ReLU layer and a linear
  output (17 action logits; one value): separate dense torsos for actor and critic on one convolutional encoder,
  as the baselines' pixel actor-critic has them (its actor adds a 17 x 17 layer, left out: no cost to speak of);
  orthogonal initialisation, zero biases;
- GAE, the clipped surrogate with a clipped value loss and an entropy bonus, advantages normalised per minibatch;
- ``epochs`` passes of ``minibatches`` shuffled minibatches over the num_steps x num_envs samples, Adam with
  global-norm gradient clipping at a constant learning rate (the baselines anneal it: the same work per update);
- the whole update, rollout included, is one jitted function ``update(runner) -> (runner, metrics)``.

    from benchmarks.craftax_ppo import PpoConfig, make_trainer
    init, update = make_trainer(PpoConfig(num_envs=64, num_steps=10))
    runner = jax.jit(init)(jax.random.PRNGKey(0))
    runner, metrics = update(runner)

The defaults are the baselines' PPO settings (lr 2e-4, 4 epochs of 8 minibatches, gamma 0.99, GAE lambda 0.8, clip
0.2, entropy 0.01, value 0.5, gradient norm 1.0, width 512; 64-step rollouts of 1,024 envs there), except that
bench_stages.py sets ``num_envs`` and ``num_steps`` to the training program's, so that both do the same env steps
per call.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

ENV_NAME = "Craftax-Classic-Pixels-v1"


@dataclasses.dataclass(frozen=True)
class PpoConfig:
    num_envs: int = 64
    num_steps: int = 64  # rollout length per update
    epochs: int = 4
    minibatches: int = 8  # per epoch, over num_steps * num_envs samples
    lr: float = 2e-4
    gamma: float = 0.99
    gae_lambda: float = 0.8
    clip_eps: float = 0.2  # ratio clip and value clip
    entropy_coef: float = 0.01
    value_coef: float = 0.5
    max_grad_norm: float = 1.0
    width: int = 512  # each head's dense layer

    def __post_init__(self):
        for name in ("num_envs", "num_steps", "epochs", "minibatches", "width"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"PpoConfig.{name}={value!r}; accepted: an integer >= 1")
        if self.minibatches > self.num_envs * self.num_steps:
            raise ValueError(f"PpoConfig.minibatches={self.minibatches} exceeds the {self.num_envs * self.num_steps} "
                             "samples of an update; accepted: at most num_envs * num_steps")


def parse_overrides(text: str, base: PpoConfig | None = None) -> PpoConfig:
    """``"epochs=8,minibatches=4"`` -> a PpoConfig with those fields changed (ints stay ints, floats floats)."""
    base = base or PpoConfig()
    types = {f.name: type(getattr(base, f.name)) for f in dataclasses.fields(base)}
    changes = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        key, sep, value = item.partition("=")
        if not sep or key not in types:
            raise ValueError(f"Craftax PPO override {item!r}; accepted: KEY=VALUE with KEY one of "
                             f"{', '.join(types)}")
        try:
            changes[key] = types[key](value)
        except ValueError:
            kind = "an integer" if types[key] is int else "a number"
            raise ValueError(f"Craftax PPO override {item!r}: {value!r} is not {kind}") from None
    return dataclasses.replace(base, **changes)


class ConvActorCritic(nn.Module):
    num_actions: int
    width: int = 512

    @nn.compact
    def __call__(self, obs):
        torso = nn.initializers.orthogonal(np.sqrt(2))
        x = obs.astype(jnp.float32)  # the network runs in float32 whatever the renderer's float type
        x = nn.relu(nn.Conv(16, (8, 8), strides=(4, 4), padding="SAME", kernel_init=torso)(x))
        x = nn.relu(nn.Conv(32, (4, 4), strides=(2, 2), padding="SAME", kernel_init=torso)(x))
        x = x.reshape(*x.shape[:-3], -1)
        actor = nn.relu(nn.Dense(self.width, kernel_init=torso)(x))
        logits = nn.Dense(self.num_actions, kernel_init=nn.initializers.orthogonal(0.01))(actor)
        critic = nn.relu(nn.Dense(self.width, kernel_init=torso)(x))
        value = nn.Dense(1, kernel_init=nn.initializers.orthogonal(1.0))(critic)
        return logits, value[..., 0]


class Runner(NamedTuple):
    params: dict
    opt_state: optax.OptState
    env_state: object
    obs: jax.Array  # [num_envs, 63, 63, 3]
    key: jax.Array


class Transition(NamedTuple):
    obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array
    done: jax.Array


def _log_prob(logits, action):
    return jnp.take_along_axis(jax.nn.log_softmax(logits), action[..., None], axis=-1)[..., 0]


def make_trainer(cfg: PpoConfig = PpoConfig(), env_name: str = ENV_NAME):
    """(init(key) -> Runner, update): ``update`` is jitted, ``Runner -> (Runner, metrics)``, one PPO update of
    ``cfg.num_steps x cfg.num_envs`` env steps. Needs craftax (``pip install -e ".[bench]"``)."""
    from craftax.craftax_env import make_craftax_env_from_name

    env = make_craftax_env_from_name(env_name, auto_reset=True)
    env_params = env.default_params
    net = ConvActorCritic(env.action_space(env_params).n, cfg.width)
    optimizer = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), optax.adam(cfg.lr, eps=1e-5))
    batch_size = cfg.num_envs * cfg.num_steps
    minibatch_size = batch_size // cfg.minibatches  # a remainder of the shuffled samples sits out that epoch

    def init(key) -> Runner:
        k_net, k_env, k_run = jax.random.split(key, 3)
        obs, env_state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_env, cfg.num_envs), env_params)
        params = net.init(k_net, obs[:1])
        return Runner(params, optimizer.init(params), env_state, obs, k_run)

    def env_step(runner: Runner, _):
        key, k_act, k_step = jax.random.split(runner.key, 3)
        logits, value = net.apply(runner.params, runner.obs)
        action = jax.random.categorical(k_act, logits)
        obs, env_state, reward, done, _ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
            jax.random.split(k_step, cfg.num_envs), runner.env_state, action, env_params)
        step = Transition(runner.obs, action, _log_prob(logits, action), value, reward, done)
        return runner._replace(env_state=env_state, obs=obs, key=key), step

    def advantages(traj: Transition, last_value):
        """GAE backwards over the rollout; ``done`` marks the step whose next observation is a reset one."""

        def back(carry, step):
            gae, next_value = carry
            reward, value, done = step
            live = 1.0 - done.astype(jnp.float32)
            delta = reward + cfg.gamma * next_value * live - value
            gae = delta + cfg.gamma * cfg.gae_lambda * live * gae
            return (gae, value), gae

        _, adv = jax.lax.scan(back, (jnp.zeros_like(last_value), last_value),
                              (traj.reward, traj.value, traj.done), reverse=True)
        return adv, adv + traj.value

    def loss_fn(params, mb: Transition, adv, target):
        logits, value = net.apply(params, mb.obs)
        log_prob = _log_prob(logits, mb.action)
        ratio = jnp.exp(log_prob - mb.log_prob)
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        policy_loss = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - cfg.clip_eps, 1 + cfg.clip_eps) * adv).mean()
        value_clipped = mb.value + jnp.clip(value - mb.value, -cfg.clip_eps, cfg.clip_eps)
        value_loss = 0.5 * jnp.maximum((value - target) ** 2, (value_clipped - target) ** 2).mean()
        log_p = jax.nn.log_softmax(logits)
        entropy = -(jnp.exp(log_p) * log_p).sum(-1).mean()
        total = policy_loss + cfg.value_coef * value_loss - cfg.entropy_coef * entropy
        return total, (policy_loss, value_loss, entropy)

    def sgd_step(carry, mb):
        params, opt_state = carry
        (total, parts), grads = jax.value_and_grad(loss_fn, has_aux=True)(params, *mb)
        updates, opt_state = optimizer.update(grads, opt_state, params)
        return (optax.apply_updates(params, updates), opt_state), (total, *parts)

    @jax.jit
    def update(runner: Runner):
        runner, traj = jax.lax.scan(env_step, runner, None, cfg.num_steps)
        _, last_value = net.apply(runner.params, runner.obs)
        adv, target = advantages(traj, last_value)
        samples = jax.tree.map(lambda x: x.reshape(batch_size, *x.shape[2:]), (traj, adv, target))

        def epoch(carry, key):
            order = jax.random.permutation(key, batch_size)[: cfg.minibatches * minibatch_size]
            mbs = jax.tree.map(lambda x: x[order].reshape(cfg.minibatches, minibatch_size, *x.shape[1:]), samples)
            return jax.lax.scan(sgd_step, carry, mbs)

        key, k_epochs = jax.random.split(runner.key)
        (params, opt_state), losses = jax.lax.scan(
            epoch, (runner.params, runner.opt_state), jax.random.split(k_epochs, cfg.epochs))
        total, policy_loss, value_loss, entropy = (x.mean() for x in losses)
        metrics = {"loss": total, "policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy,
                   "reward": traj.reward.mean(), "episodes": traj.done.sum()}
        return runner._replace(params=params, opt_state=opt_state, key=key), metrics

    return init, update


def bench_program(num_envs: int, num_steps: int, cfg: PpoConfig = PpoConfig()):
    """(jitted fn, args_fn(i) -> args, env steps per call) for bench_stages.py, shaped like stage (e): one call is
    one update of ``num_envs x num_steps`` env steps from the same initial runner with a fresh key (``i``); the
    runner is built once here, outside the timed program."""
    cfg = dataclasses.replace(cfg, num_envs=num_envs, num_steps=num_steps)
    init, update = make_trainer(cfg)
    runner = jax.jit(init)(jax.random.PRNGKey(0))
    fn = jax.jit(lambda r: update(r)[1]["loss"])
    return fn, lambda i: (runner._replace(key=jax.random.PRNGKey(i)),), num_envs * num_steps
