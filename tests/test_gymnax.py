"""The world as a gymnax Environment: its spaces and action encoding, gymnax's auto-reset contract under its own
LogWrapper with vmap, and a few updates of a PureJaxRL-style PPO loop (written here) through gymnax's wrappers."""

from typing import NamedTuple

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from gymnax.environments import spaces
from gymnax.wrappers import FlattenObservationWrapper, LegacyStepAPIWrapper, LogWrapper
from world_fixtures import flat_world

from copl_jax.world import gymnax as world_gymnax
from copl_jax.world.blocks import NUM_BLOCKS
from copl_jax.world.gymnax import VECTOR_SLICES, VoxelGymnaxEnv, decode_action, encode_action


def capped(params, max_steps):
    """``params`` with every instruction's episode budget set to ``max_steps`` (an array field: no recompile)."""
    return params.replace(tasks=params.tasks.replace(max_steps=jnp.full_like(params.tasks.max_steps, max_steps)))


@pytest.fixture(scope="module")
def world():
    return flat_world("hunt_cow")


def test_flat_actions_encode_movement_and_interaction_and_out_of_range_is_the_noop():
    pairs = np.array([[m, i] for m in range(12) for i in range(3)])
    np.testing.assert_array_equal(decode_action(jnp.arange(36)), pairs)
    np.testing.assert_array_equal(encode_action(pairs[:, 0], pairs[:, 1]), np.arange(36))
    np.testing.assert_array_equal(decode_action(jnp.array([-1, 36, 100])), np.zeros((3, 2)))
    assert decode_action(jnp.int32(3 * 10 + 1)).tolist() == [10, 1]  # yaw_left + attack


def test_spaces_contain_their_samples_and_describe_each_mode(world):
    env = VoxelGymnaxEnv(*world)
    params = env.default_params
    keys = jax.random.split(jax.random.PRNGKey(0), 2000)
    action_space = env.action_space(params)
    assert isinstance(action_space, spaces.Discrete) and action_space.n == env.num_actions == 36
    actions = jax.jit(jax.vmap(action_space.sample))(keys)
    assert bool(jnp.all(jax.jit(jax.vmap(action_space.contains))(actions)))
    assert set(np.asarray(actions).tolist()) == set(range(36))
    assert not bool(action_space.contains(36)) and not bool(action_space.contains(-1))

    obs_space = env.observation_space(params)
    assert obs_space.shape == (38,) and obs_space.dtype == jnp.float32
    assert bool(jax.jit(lambda k: jnp.all(jax.vmap(obs_space.contains)(jax.vmap(obs_space.sample)(k))))(keys))
    assert np.asarray(obs_space.high)[VECTOR_SLICES["prev_action"]].tolist() == [11, 2]
    assert np.asarray(obs_space.high)[VECTOR_SLICES["voxels"]].tolist() == [NUM_BLOCKS - 1] * 27
    assert np.asarray(obs_space.low)[VECTOR_SLICES["compass"]].tolist() == [-1] * 4
    assert env.name == "copl_jax/hunt_cow" and not params.render

    pixels = VoxelGymnaxEnv(*world, observation="pixels")
    assert pixels.default_params.render
    assert pixels.observation_space(pixels.default_params).shape == (40, 64, 3)
    flat = FlattenObservationWrapper(pixels)
    assert flat.observation_space(pixels.default_params).shape == (40 * 64 * 3,)

    for render, keys_expected in ((False, 6), (True, 7)):
        wrapped = VoxelGymnaxEnv(world[0], world[1].replace(render=render), observation="dict")
        space = wrapped.observation_space(wrapped.default_params)
        assert len(space.spaces) == keys_expected and ("rgb" in space.spaces) == render
    assert space.spaces["rgb"].shape == (40, 64, 3) and space.spaces["rgb"].dtype == jnp.uint8
    fields = VoxelGymnaxEnv(*world, observation="dict").observation_space(params)
    assert bool(jax.jit(lambda k: fields.contains(fields.sample(k)))(jax.random.PRNGKey(1)))

    pairs = VoxelGymnaxEnv(*world, actions="tuple")
    tuple_space = pairs.action_space(pairs.default_params)
    assert isinstance(tuple_space, spaces.Tuple) and [s.n for s in tuple_space.spaces] == [12, 3]
    assert bool(tuple_space.contains(tuple_space.sample(jax.random.PRNGKey(2))))
    assert pairs.world_action((5, 1)).tolist() == [5, 1]
    assert pairs.world_action(jnp.array([13, 2])).tolist() == [0, 2]
    assert pairs.world_action((4, -1)).tolist() == [4, 0]


def test_dict_observations_of_a_reset_lie_in_their_space(world):
    env = VoxelGymnaxEnv(*world, observation="dict")
    obs, state = env.reset(jax.random.PRNGKey(3))
    assert bool(env.observation_space(env.default_params).contains(obs))
    assert obs["voxels"].shape == (27,) and obs["prev_action"].tolist() == [0, 0]
    np.testing.assert_allclose(obs["gps"], state.agent.pos / np.array(state.blocks.shape), rtol=1e-6)


def test_bad_modes_and_render_conflicts_are_refused_before_any_world_is_built(world):
    with pytest.raises(ValueError, match=r"observation='image'; accepted: 'vector', 'pixels', 'dict'"):
        world_gymnax.make("hunt_cow", observation="image")
    with pytest.raises(ValueError, match=r"actions='multi'; accepted: 'discrete', 'tuple'"):
        VoxelGymnaxEnv(*world, actions="multi")
    with pytest.raises(ValueError, match=r"render=True with observation='vector'"):
        world_gymnax.make("hunt_cow", render=True)
    with pytest.raises(ValueError, match=r"render=False with observation='pixels'"):
        world_gymnax.make("hunt_cow", observation="pixels", render=False)
    with pytest.raises(ValueError, match=r"unknown task 'hunt_dragon'"):
        world_gymnax.make("hunt_dragon")


def test_log_wrapper_under_vmap_follows_gymnax_auto_reset(world):
    """Walking forward (no interaction: nothing can end the episode early) with a 3-step budget: every env truncates
    on its 3rd step, comes back reset, and LogWrapper reports the episode."""
    base = VoxelGymnaxEnv(*world)
    params = capped(base.default_params, 3)
    env = LogWrapper(base)
    num_envs, num_steps = 4, 5
    forward = jnp.full(num_envs, encode_action(1, 0))

    @jax.jit
    def rollout(key):
        k_reset, k_steps = jax.random.split(key)
        obs, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_reset, num_envs), params)

        def body(state, k):
            obs, state, reward, terminated, truncated, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(k, num_envs), state, forward, params)
            return state, (obs, state.env_state.step_count, reward, terminated, truncated, info)

        return obs, jax.lax.scan(body, state, jax.random.split(k_steps, num_steps))[1]

    obs0, (obs, step_count, reward, terminated, truncated, info) = rollout(jax.random.PRNGKey(4))
    space = base.observation_space(params)
    chex.assert_shape(obs, (num_steps, num_envs, 38))
    contained = jax.vmap(space.contains)
    assert bool(jnp.all(contained(obs.reshape(-1, 38)))) and bool(jnp.all(contained(obs0)))
    ended = np.array([False, False, True, False, False])[:, None].repeat(num_envs, 1)
    np.testing.assert_array_equal(truncated, ended)
    np.testing.assert_array_equal(terminated, np.zeros_like(ended))
    np.testing.assert_array_equal(info["returned_episode"], ended)
    np.testing.assert_array_equal(step_count, np.array([1, 2, 0, 1, 2])[:, None].repeat(num_envs, 1))
    prev = obs[..., VECTOR_SLICES["prev_action"]]
    np.testing.assert_array_equal(prev[:, 0], [[1, 0], [1, 0], [0, 0], [1, 0], [1, 0]])  # the reset obs at step 3
    np.testing.assert_array_equal(info["final_observation"][2, :, VECTOR_SLICES["prev_action"]], [[1, 0]] * num_envs)
    np.testing.assert_array_equal(info["returned_episode_valid"], np.array([0, 0, 1, 1, 1], bool)[:, None]
                                  .repeat(num_envs, 1))
    np.testing.assert_array_equal(info["returned_episode_lengths"][2:], 3)
    np.testing.assert_array_equal(info["returned_episode_returns"], 0.0)
    np.testing.assert_array_equal(reward, 0.0)


# ---------------------------------------------------------------------------------------------------- PPO
class ActorCritic(nn.Module):
    num_actions: int

    @nn.compact
    def __call__(self, x):
        init = nn.initializers.orthogonal
        logits = nn.Dense(self.num_actions, kernel_init=init(0.01))(nn.tanh(nn.Dense(32, kernel_init=init(2 ** .5))(x)))
        value = nn.Dense(1, kernel_init=init(1.0))(nn.tanh(nn.Dense(32, kernel_init=init(2 ** .5))(x)))
        return logits, value[..., 0]


class Transition(NamedTuple):
    obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array
    done: jax.Array


def make_train(env, params, *, num_envs, num_steps, num_updates, num_minibatches, gamma=0.99, lam=0.95, clip=0.2,
               vf_coef=0.5, ent_coef=0.01, lr=2.5e-4):
    """PureJaxRL's PPO shape: vmapped five-value env steps in a scan, GAE, clipped policy and value losses, one
    epoch of shuffled minibatches per update; the whole run one jitted function."""
    net = ActorCritic(env.action_space(params).n)
    tx = optax.chain(optax.clip_by_global_norm(0.5), optax.adam(lr, eps=1e-5))
    batch_size = num_envs * num_steps

    def log_prob_of(logits, action):
        return jnp.take_along_axis(jax.nn.log_softmax(logits), action[..., None], -1)[..., 0]

    def loss_fn(net_params, t: Transition, advantage, target):
        logits, value = net.apply(net_params, t.obs)
        log_p = jax.nn.log_softmax(logits)
        value_clipped = t.value + jnp.clip(value - t.value, -clip, clip)
        value_loss = 0.5 * jnp.maximum((value - target) ** 2, (value_clipped - target) ** 2).mean()
        ratio = jnp.exp(log_prob_of(logits, t.action) - t.log_prob)
        adv = (advantage - advantage.mean()) / (advantage.std() + 1e-8)
        policy_loss = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - clip, 1 + clip) * adv).mean()
        entropy = -(jnp.exp(log_p) * log_p).sum(-1).mean()
        return policy_loss + vf_coef * value_loss - ent_coef * entropy

    def env_step(carry, _):
        net_params, env_state, obs, key = carry
        key, k_act, k_step = jax.random.split(key, 3)
        logits, value = net.apply(net_params, obs)
        action = jax.random.categorical(k_act, logits)
        next_obs, env_state, reward, done, info = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
            jax.random.split(k_step, num_envs), env_state, action, params)
        return (net_params, env_state, next_obs, key), (Transition(obs, action, log_prob_of(logits, action), value,
                                                                   reward, done), info)

    def gae(traj: Transition, last_value):
        def back(carry, t):
            advantage, next_value = carry
            not_done = 1.0 - t.done.astype(jnp.float32)
            delta = t.reward + gamma * next_value * not_done - t.value
            advantage = delta + gamma * lam * not_done * advantage
            return (advantage, t.value), advantage

        return jax.lax.scan(back, (jnp.zeros_like(last_value), last_value), traj, reverse=True)[1]

    def update(carry, _):
        net_params, opt_state, env_state, obs, key = carry
        (_, env_state, obs, key), (traj, info) = jax.lax.scan(env_step, (net_params, env_state, obs, key), None,
                                                              num_steps)
        advantage = gae(traj, net.apply(net_params, obs)[1])
        batch = jax.tree.map(lambda x: x.reshape((batch_size,) + x.shape[2:]),
                             (traj, advantage, advantage + traj.value))
        key, k_perm = jax.random.split(key)
        order = jax.random.permutation(k_perm, batch_size)
        minibatches = jax.tree.map(lambda x: x[order].reshape((num_minibatches, -1) + x.shape[1:]), batch)

        def minibatch_step(carry, mb):
            net_params, opt_state = carry
            loss, grads = jax.value_and_grad(loss_fn)(net_params, *mb)
            updates, opt_state = tx.update(grads, opt_state, net_params)
            return (optax.apply_updates(net_params, updates), opt_state), loss

        (net_params, opt_state), losses = jax.lax.scan(minibatch_step, (net_params, opt_state), minibatches)
        return (net_params, opt_state, env_state, obs, key), (losses, info)

    @jax.jit
    def train(key):
        key, k_net, k_env = jax.random.split(key, 3)
        net_params = net.init(k_net, jnp.zeros(env.observation_space(params).shape))
        obs, env_state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_env, num_envs), params)
        carry = (net_params, tx.init(net_params), env_state, obs, key)
        (final_params, *_), (losses, info) = jax.lax.scan(update, carry, None, num_updates)
        return net_params, final_params, losses, info

    return train


def test_a_purejaxrl_style_ppo_trains_through_gymnax_wrappers(world):
    base = VoxelGymnaxEnv(*world)
    params = capped(base.default_params, 8)
    # PureJaxRL's wrapper stack; its ppo.py reads the five-value step of gymnax 0.x, which LegacyStepAPIWrapper gives
    env = LegacyStepAPIWrapper(LogWrapper(FlattenObservationWrapper(base)))
    train = make_train(env, params, num_envs=4, num_steps=16, num_updates=2, num_minibatches=2)
    initial, final, losses, info = train(jax.random.PRNGKey(5))

    chex.assert_shape(losses, (2, 2))
    assert bool(jnp.all(jnp.isfinite(losses)))
    changed = jax.tree.map(lambda a, b: bool(jnp.any(a != b)), initial, final)
    assert all(jax.tree.leaves(changed)), changed
    # 32 steps per env with an 8-step budget: every env ended episodes, each of length 8 unless it ended earlier on
    # an event, and returned 100 for a success, else 0
    done = np.asarray(info["returned_episode"])
    lengths, terminated = np.asarray(info["returned_episode_lengths"])[done], np.asarray(info["terminated"])[done]
    assert done.any(axis=(0, 1)).all()
    assert np.all((lengths == 8) | (terminated & (lengths < 8)))
    np.testing.assert_array_equal(np.asarray(info["returned_episode_returns"])[done],
                                  100.0 * np.asarray(info["success"])[done])
