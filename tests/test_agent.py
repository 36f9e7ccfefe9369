"""The agent network and PPO on tiny shapes: GAE against NumPy, chunked BPTT against a full pass, GRU resets at
episode starts, the action distribution, and PPO learning a toy task."""

import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from copl_jax.agent.network import ActorCritic, AgentConfig, MultiCategorical, dummy_input, init_agent, unroll
from copl_jax.agent.ppo import PpoConfig, Transition, gae, make_optimizer, ppo_update, to_chunks

TINY = AgentConfig(task_rep="copl", task_rep_dim=6, num_tasks=2, branch_width=8, fusion_width=16, hidden_size=8,
                   head_width=8)
D = 4


@functools.partial(jax.jit, static_argnums=1)  # one program per shape, not one per random draw
def random_inputs(key, shape):
    ks = jax.random.split(key, 6)
    x = dummy_input(TINY, D, shape)
    return x.replace(compass=jax.random.normal(ks[0], shape + (4,)), gps=jax.random.uniform(ks[1], shape + (3,)),
                     voxels=jax.random.randint(ks[2], shape + (27,), 0, 10),
                     task_id=jax.random.randint(ks[3], shape, 0, 2),
                     image_emb=jax.random.normal(ks[4], shape + (D,)),
                     task_rep=jax.random.uniform(ks[5], shape + (6,)))


@pytest.fixture(scope="module")
def net_params():
    net = ActorCritic(TINY)
    return net, jax.jit(lambda key: init_agent(key, net, D))(jax.random.PRNGKey(0))  # one program, not one per op


def numpy_gae(r, v, d, last, gamma, lam):
    t_len = len(r)
    adv = np.zeros_like(r)
    next_adv, next_v = np.zeros_like(last), last
    for t in reversed(range(t_len)):
        nd = 1.0 - d[t]
        delta = r[t] + gamma * next_v * nd - v[t]
        next_adv = delta + gamma * lam * nd * next_adv
        adv[t] = next_adv
        next_v = v[t]
    return adv


def test_gae_matches_numpy_reference():
    rng = np.random.default_rng(0)
    r, v = rng.normal(size=(13, 3)).astype(np.float32), rng.normal(size=(13, 3)).astype(np.float32)
    d = rng.random((13, 3)) < 0.2
    last = rng.normal(size=3).astype(np.float32)
    adv, targets = gae(jnp.asarray(r), jnp.asarray(v), jnp.asarray(d), jnp.asarray(last), 0.99, 0.95)
    expected = numpy_gae(r, v, d.astype(np.float32), last, 0.99, 0.95)
    np.testing.assert_allclose(adv, expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(targets, expected + v, rtol=1e-5, atol=1e-5)


def test_gae_hand_computed_two_steps():
    # r = [1, 2], v = [0.5, 1], no done, last value 3, gamma 0.5, lambda 1:
    # delta1 = 2 + 0.5*3 - 1 = 2.5; delta0 = 1 + 0.5*1 - 0.5 = 1; A0 = 1 + 0.5*2.5 = 2.25
    adv, _ = gae(jnp.array([1.0, 2.0]), jnp.array([0.5, 1.0]), jnp.array([False, False]), jnp.array(3.0), 0.5, 1.0)
    np.testing.assert_allclose(adv, [2.25, 2.5], rtol=1e-6)
    # a done at step 0 cuts the bootstrap: A0 = 1 - 0.5
    adv, _ = gae(jnp.array([1.0, 2.0]), jnp.array([0.5, 1.0]), jnp.array([True, False]), jnp.array(3.0), 0.5, 1.0)
    np.testing.assert_allclose(adv[0], 0.5, rtol=1e-6)


def test_chunked_bptt_equals_full_sequence(net_params):
    net, params = net_params
    t_len, b, chunk = 20, 3, 10
    inputs = random_inputs(jax.random.PRNGKey(1), (t_len, b))
    starts = jnp.zeros((t_len, b), bool).at[0].set(True).at[7, 1].set(True).at[13, 2].set(True)
    h0 = jnp.zeros((b, TINY.hidden_size))

    @jax.jit  # both passes in one program (op by op, each op compiles on its own)
    def passes(params, inputs, starts):
        # the full pass, recording the hidden state carried into each step (what the rollout stores)
        def step(h, xs):
            x, s = xs
            h_new, dist, value = net.apply(params, h, x, s)
            return h_new, (h, dist.move_logits, value)

        _, (hiddens, logits, values) = jax.lax.scan(step, h0, (inputs, starts))
        chunks = jax.tree.map(lambda x: to_chunks(x, chunk), (inputs, starts, hiddens))
        _, dist_c, values_c = unroll(net, params, chunks[2][0], chunks[0], chunks[1])
        return values_c, to_chunks(values, chunk), dist_c.move_logits, to_chunks(logits, chunk)

    values_c, values, logits_c, logits = passes(params, inputs, starts)
    np.testing.assert_allclose(values_c, values, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(logits_c, logits, rtol=1e-5, atol=1e-6)


def test_to_chunks_layout():
    x = jnp.arange(6 * 2).reshape(6, 2)  # [T=6, B=2], value = 2 t + b
    c = to_chunks(x, 3)  # [L=3, N=4], chunk n = (t // 3) * 2 + b
    np.testing.assert_array_equal(c[:, 0], [0, 2, 4])  # t 0..2, env 0
    np.testing.assert_array_equal(c[:, 3], [7, 9, 11])  # t 3..5, env 1


def test_hidden_state_resets_at_episode_start(net_params):
    net, params = net_params
    x = random_inputs(jax.random.PRNGKey(2), (4,))
    stale = jax.random.normal(jax.random.PRNGKey(3), (4, TINY.hidden_size)) * 3
    apply = jax.jit(net.apply)  # three calls of one program
    h_reset, dist_reset, v_reset = apply(params, stale, x, jnp.ones(4, bool))
    h_fresh, dist_fresh, v_fresh = apply(params, jnp.zeros((4, TINY.hidden_size)), x, jnp.zeros(4, bool))
    np.testing.assert_allclose(h_reset, h_fresh, rtol=1e-6)
    np.testing.assert_allclose(v_reset, v_fresh, rtol=1e-6)
    _, _, v_stale = apply(params, stale, x, jnp.zeros(4, bool))
    assert not np.allclose(v_stale, v_fresh)  # without the reset the old state does matter


def test_multicategorical_log_prob_and_entropy():
    move = jnp.log(jnp.array([0.5, 0.25, 0.25] + [1e-9] * 9))
    act = jnp.log(jnp.array([0.5, 0.5, 1e-9]))
    dist = MultiCategorical(move, act)
    np.testing.assert_allclose(dist.log_prob(jnp.array([1, 0])), np.log(0.25 * 0.5), rtol=1e-5)
    expected_h = -(0.5 * np.log(0.5) + 2 * 0.25 * np.log(0.25)) + np.log(2)
    np.testing.assert_allclose(dist.entropy(), expected_h, rtol=1e-4)
    samples = jax.vmap(dist.sample)(jax.random.split(jax.random.PRNGKey(0), 2000))
    chex.assert_shape(samples, (2000, 2))
    assert set(np.unique(samples[:, 0])) <= {0, 1, 2} and set(np.unique(samples[:, 1])) <= {0, 1}
    assert abs(float((samples[:, 0] == 0).mean()) - 0.5) < 0.05
    # both heads come from one Gumbel draw: each keeps its own law and they stay independent
    assert abs(float((samples[:, 1] == 0).mean()) - 0.5) < 0.05
    assert abs(float(((samples[:, 0] == 0) & (samples[:, 1] == 0)).mean()) - 0.25) < 0.04


def test_unknown_task_representation_is_refused():
    with pytest.raises(ValueError, match="accepted: copl, lcrl_t"):
        AgentConfig(task_rep="clip")


def test_ppo_config_checks_divisibility():
    with pytest.raises(ValueError, match="multiple of chunk_length"):
        PpoConfig(num_steps=15, chunk_length=10)
    with pytest.raises(ValueError, match="minibatches=3"):
        PpoConfig(num_envs=4, num_steps=10, chunk_length=10, minibatches=3)


def test_ppo_learns_a_toy_task(net_params):
    """A one-step contextual bandit: the task representation is a one-hot of the rewarded movement action."""
    net, params = net_params
    cfg = PpoConfig(num_envs=32, num_steps=10, epochs=4, minibatches=2, chunk_length=10, lr=3e-3, entropy_coef=0.0)
    optimizer = make_optimizer(cfg)
    opt_state = optimizer.init(params)

    def update(carry, key):
        params, opt_state = carry
        k_x, k_a, k_u = jax.random.split(key, 3)
        inputs = random_inputs(k_x, (cfg.num_steps, cfg.num_envs))
        goal = jax.random.randint(k_x, (cfg.num_steps, cfg.num_envs), 0, 6)
        inputs = inputs.replace(task_rep=jax.nn.one_hot(goal, 6))
        hidden = jnp.zeros((cfg.num_steps, cfg.num_envs, TINY.hidden_size))
        start = jnp.ones((cfg.num_steps, cfg.num_envs), bool)
        _, dist, value = net.apply(params, hidden, inputs, start)
        action = dist.sample(k_a)
        correct = action[..., 0] == goal
        reward = correct.astype(jnp.float32)
        done = jnp.ones_like(start)
        batch = Transition(inputs, start, hidden, action, dist.log_prob(action), value, reward, done)
        adv, targets = gae(reward, value, done, jnp.zeros(cfg.num_envs), cfg.gamma, cfg.gae_lambda)
        params, opt_state, _ = ppo_update(net, optimizer, params, opt_state, batch, adv, targets, k_u, cfg)
        return (params, opt_state), correct.mean()

    (_, _), accuracy = jax.jit(lambda c, k: jax.lax.scan(update, c, k))(
        (params, opt_state), jax.random.split(jax.random.PRNGKey(5), 150))
    assert accuracy[:3].mean() < 0.3  # chance is 1/12
    assert accuracy[-10:].mean() > 0.8
