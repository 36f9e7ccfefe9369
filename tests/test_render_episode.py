"""Along expert episodes the target's pixel area grows as it gets nearer (the premise of the focal reward)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from scipy.stats import spearmanr

from copl_jax.world import expert, make
from copl_jax.world.classes import CLASS
from copl_jax.world.render import render
from copl_jax.world.targets import nearest_target

EPISODES, STEPS = 4, 120


def test_target_area_grows_as_distance_shrinks():
    env, params = make("hunt_cow", pool_size=4)  # render() below draws the frames; the step needs none

    def episode(key):
        _, state = env.reset(key, params)

        def body(carry, k):
            state, done = carry
            k_act, k_step = jax.random.split(k)
            _, seg = render(state, params)
            target = nearest_target(state, params)  # distance and visibility of the rendered state
            _, state, _, terminated, truncated, _ = env.step(k_step, state, expert.act(k_act, state, params), params)
            return (state, done | terminated | truncated), (jnp.sum(seg == CLASS["cow"]), target.distance,
                                                            target.in_view, done)

        return jax.lax.scan(body, (state, jnp.bool_(False)), jax.random.split(key, STEPS))[1]

    keys = jax.random.split(jax.random.PRNGKey(11), EPISODES)
    areas, distances, in_view, done = map(np.asarray, jax.jit(jax.vmap(episode))(keys))
    keep = in_view & ~done & (areas > 0)
    assert keep.sum() >= 40, f"only {keep.sum()} in-view steps"
    rho = spearmanr(areas[keep], distances[keep]).statistic
    assert rho <= -0.8, f"Spearman(area, distance) = {rho:.3f} over {keep.sum()} steps"
