"""The world as a Gymnasium env: Gymnasium's own checker, refused actions, the jitted step's documented handling of
out-of-range actions, vectorising through SyncVectorEnv and through the vmapped VoxelGymVectorEnv, registration."""

import warnings

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from world_fixtures import flat_world

from copl_jax.world import TASKS
from copl_jax.world import gymnasium as world_gym
from copl_jax.world.gymnasium import VoxelGymEnv, VoxelGymVectorEnv


@pytest.fixture(scope="module")
def world():
    return flat_world("hunt_cow")


def test_passes_gymnasiums_env_checker_with_rgb_array_rendering(world):
    env = VoxelGymEnv.from_world(*world, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    # the one warning left: an env built without gymnasium.make has no spec to re-make in other render modes
    complaints = [str(w.message) for w in caught if "WARN" in str(w.message) and "not having a spec" not in
                  str(w.message)]
    assert complaints == []
    frame = env.render()
    assert frame.shape == (40, 64, 3) and frame.dtype == np.uint8
    assert frame[0].mean() != frame[-1].mean()  # sky above, grass below
    assert VoxelGymEnv.from_world(*world).render() is None  # no render_mode: nothing drawn


def test_actions_outside_the_space_are_refused_with_the_action_and_the_space(world):
    env = VoxelGymEnv.from_world(*world)
    for bad in ([20, 5], [-1, 0], [1.5, 0.0], np.array([12, 0]), np.array([0, 3]), [1, 2, 0], 5, "forward"):
        with pytest.raises(ValueError, match=r"^action .* is outside the action space MultiDiscrete\(\[12, 3\]\); "
                                             r"accepted: integers of shape \(2,\), movement 0..11 .* "
                                             r"interaction 0..2") as err:
            env.step(bad)
        assert "\n" not in str(err.value)
    with pytest.raises(RuntimeError, match=r"step\(\) before reset\(\)"):
        env.step([1, 0])
    env.reset(seed=0)
    obs, *_ = env.step(np.array([10, 1], np.int32))
    assert obs["prev_action"].tolist() == [10, 1]
    # a 1-step budget (an array field of params: the same compiled step) ends the episode; no step past its end
    env.params = env.params.replace(tasks=env.params.tasks.replace(max_steps=jnp.ones_like(env.params.tasks.max_steps)))
    env.reset(seed=0)
    *_, truncated, _ = env.step([0, 0])
    assert truncated is True
    with pytest.raises(RuntimeError, match=r"step\(\) after the episode ended \(terminated or truncated\)"):
        env.step([0, 0])
    with pytest.raises(ValueError, match=r"render_mode='human'; accepted: None, 'rgb_array'"):
        VoxelGymEnv.from_world(*world, render_mode="human")
    with pytest.raises(ValueError, match=r"options=\{'level': 2\}; accepted: None or \{\}"):
        env.reset(options={"level": 2})


def test_the_jitted_world_step_takes_out_of_range_actions_as_the_noop(world):
    """What VoxelWorld.step's docstring says, and why the Gymnasium env refuses them (the adapter's own compiled
    step program is reused here)."""
    env, params = world
    env = world_gym._canonical(env)
    _, state = world_gym._reset(env, jax.random.PRNGKey(1), params)
    key = jax.random.PRNGKey(2)
    _, noop, *_ = world_gym._step(env, key, state, jnp.array([0, 0]), params)
    for action in ([20, 5], [-1, 0], [12, 3]):
        obs, moved, *_ = world_gym._step(env, key, state, jnp.array(action), params)
        same = jax.tree.map(lambda a, b: bool(jnp.array_equal(a, b)), moved.replace(prev_action=noop.prev_action), noop)
        assert all(jax.tree.leaves(same)), (action, same)
        assert moved.prev_action.tolist() == obs.prev_action.tolist() == action


def test_sync_vector_env_steps_each_world(world):
    envs = gymnasium.vector.SyncVectorEnv([lambda: VoxelGymEnv.from_world(*world) for _ in range(2)])
    obs, _ = envs.reset(seed=3)
    assert obs["gps"].shape == (2, 3) and obs in envs.observation_space
    yaw = np.degrees(np.arctan2(obs["compass"][:, 0], obs["compass"][:, 1]))
    obs, reward, terminated, truncated, _ = envs.step(np.array([[1, 0], [10, 0]]))  # forward; yaw_left
    assert obs in envs.observation_space
    assert obs["prev_action"].tolist() == [[1, 0], [10, 0]]
    turned = np.radians(yaw[1] - 30.0)
    np.testing.assert_allclose(obs["compass"][1, :2], [np.sin(turned), np.cos(turned)], atol=1e-5)
    assert reward.tolist() == [0.0, 0.0] and not terminated.any() and not truncated.any()
    envs.close()


def test_vmapped_vector_env_auto_resets_in_the_same_step(world):
    env, params = world
    params = params.replace(tasks=params.tasks.replace(max_steps=jnp.full_like(params.tasks.max_steps, 2)))
    venv = VoxelGymVectorEnv.from_world(env, params, num_envs=3)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs, _ = venv.reset(seed=[1, 2, 3])
    again, _ = venv.reset(seed=[1, 2, 3])
    assert obs in venv.observation_space and all(np.array_equal(obs[k], again[k]) for k in obs)
    forward = np.tile([1, 0], (3, 1))

    obs, reward, terminated, truncated, info = venv.step(forward)
    assert obs in venv.observation_space and not truncated.any() and not info["_final_obs"].any()
    assert obs["prev_action"].tolist() == [[1, 0]] * 3 and info["episode_step"].tolist() == [1, 1, 1]

    obs, reward, terminated, truncated, info = venv.step(forward)  # the 2-step budget is spent
    assert truncated.tolist() == [True] * 3 and not terminated.any() and info["_final_obs"].all()
    assert info["episode_step"].tolist() == [2, 2, 2] and info["_episode_step"].all()
    assert obs["prev_action"].tolist() == [[0, 0]] * 3  # the next episode's first observation
    for final in info["final_obs"]:
        assert final in venv.single_observation_space and final["prev_action"].tolist() == [1, 0]
    assert obs in venv.observation_space

    with pytest.raises(ValueError, match=r"^action array\(\[\[0, 0\], \[0, 0\]\]\) is outside the action space "
                                         r"MultiDiscrete\(\[12, 3\]\) for each of 3 envs; accepted: integers of "
                                         r"shape \(3, 2\)"):
        venv.step(np.zeros((2, 2), np.int64))
    with pytest.raises(ValueError, match=r"action .* is outside the action space"):
        venv.step(np.array([[0, 0], [0, 0], [12, 0]]))
    with pytest.raises(ValueError, match=r"num_envs=0; accepted: an int >= 1"):
        VoxelGymVectorEnv.from_world(env, params, num_envs=0)
    with pytest.raises(ValueError, match=r"seed=\[1, 2\]; accepted: None, an int, or 3 ints"):
        venv.reset(seed=[1, 2])


def test_every_task_set_is_registered_with_both_entry_points():
    for task in TASKS:
        spec = gymnasium.spec(f"copl_jax/{task}-v0")
        assert spec.entry_point == "copl_jax.world.gymnasium:VoxelGymEnv"
        assert spec.vector_entry_point == "copl_jax.world.gymnasium:VoxelGymVectorEnv"
        assert spec.kwargs == {"task": task}
