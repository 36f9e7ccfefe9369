"""The world's rules: hits per animal, fleeing, breaking times, drops and pick-up, milking and shearing,
wrong-target termination, time limits, collisions, determinism, batching and bad names."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from copl_jax.world import TASKS, make
from copl_jax.world.blocks import BLOCK, BREAK_STEPS, ITEM
from copl_jax.world.interact import interact, update_drops
from copl_jax.world.mob_types import MOB, MOB_NAMES
from copl_jax.world.physics import INTERACT, MOVE
from world_fixtures import GROUND, flat_blocks, flat_world, scene

ATTACK, USE, NOOP = INTERACT["attack"], INTERACT["use"], INTERACT["noop"]
_interact = jax.jit(interact)


@pytest.fixture(scope="module")
def hunt_cow():
    return flat_world("hunt_cow")


@pytest.fixture(scope="module")
def step_env(hunt_cow):
    env, _ = hunt_cow
    return jax.jit(env.step_env)


def _in_front(kind, distance=2.0):
    return [(kind, (20.5, GROUND, 20.5 + distance))]


# Diamond sword (7 per hit): cow, sheep, pig and mushroom cow need 2 hits, the chicken 1, the rest more.
EXPECTED_HITS = {"cow": 2, "sheep": 2, "pig": 2, "chicken": 1, "mushroom_cow": 2, "spider": 3, "llama": 4,
                 "horse": 4}


@pytest.mark.parametrize("kind", MOB_NAMES)
def test_hits_to_kill_each_animal(hunt_cow, kind):
    env, params = hunt_cow
    state = scene(env, params, pitch=30.0, mobs=_in_front(kind))
    hits = 0
    for _ in range(10):
        state, events = _interact(state, ATTACK, params)
        hits += 1
        if bool(events.killed[MOB[kind]]):
            break
        assert bool(state.mobs.alive[0])
        # a second swing inside the invulnerability window does nothing
        again, ev2 = _interact(state, ATTACK, params)
        assert float(again.mobs.health[0]) == float(state.mobs.health[0]) and not bool(ev2.killed.any())
        state = state.replace(mobs=state.mobs.replace(hurt_timer=jnp.zeros_like(state.mobs.hurt_timer)))
    assert hits == EXPECTED_HITS[kind]
    assert not bool(state.mobs.alive[0])


def test_missed_attack_does_nothing(hunt_cow):
    env, params = hunt_cow
    state = scene(env, params, pitch=0.0, mobs=_in_front("chicken"))  # the crosshair passes over the chicken
    after, events = _interact(state, ATTACK, params)
    assert float(after.mobs.health[0]) == float(state.mobs.health[0]) and not bool(events.killed.any())


def test_hurt_animal_flees_faster_than_it_wanders(hunt_cow, step_env):
    env, params = hunt_cow
    state = scene(env, params, pitch=30.0, mobs=_in_front("cow", 2.0))
    start = np.asarray(state.mobs.pos[0])
    calm = state
    state, _ = _interact(state, ATTACK, params)
    assert int(state.mobs.panic_timer[0]) > 0
    key = jax.random.PRNGKey(3)
    for i in range(20):
        _, state, *_ = step_env(jax.random.fold_in(key, i), state, jnp.array([MOVE["noop"], NOOP]), params)
        _, calm, *_ = step_env(jax.random.fold_in(key, i), calm, jnp.array([MOVE["noop"], NOOP]), params)
    fled = np.asarray(state.mobs.pos[0]) - start
    agent = np.asarray(state.agent.pos)
    assert np.linalg.norm(fled[[0, 2]]) > 2.0  # flee speed 0.15 x 20 steps, less swerving
    assert np.linalg.norm((np.asarray(state.mobs.pos[0]) - agent)[[0, 2]]) > 3.0  # it went away from the agent
    assert np.linalg.norm((np.asarray(calm.mobs.pos[0]) - start)[[0, 2]]) <= 0.05 * 20 + 1e-4  # wander speed


@pytest.mark.parametrize(
    "task,task_id,block,expected",
    [
        ("chop_tree", 0, "log", 6),  # golden axe
        ("harvest", 2, "red_flower", 1),  # by hand
        ("harvest_unseen", 3, "dirt", 3),  # diamond shovel
        ("harvest_unseen", 2, "sand", 3),
        ("hunt_cow", 0, "leaves", 7),  # sword: no speed-up on leaves
        ("hunt_cow", 0, "grass", 19),
    ],
)
def test_block_breaking_takes_consecutive_attacks(task, task_id, block, expected):
    env, params = flat_world(task)
    blocks = flat_blocks()
    blocks[20, 6, 21] = BLOCK[block]  # at eye height, one block ahead
    state = scene(env, params, task_id=task_id, blocks=blocks)
    assert int(BREAK_STEPS[BLOCK[block], int(state.agent.held_item)]) == expected
    # an interruption starts the count again
    for _ in range(expected - 1):
        state, _ = _interact(state, ATTACK, params)
    if expected > 1:
        state, _ = _interact(state, NOOP, params)
        assert int(state.blocks[20, 6, 21]) == BLOCK[block]
    for i in range(expected):
        assert int(state.blocks[20, 6, 21]) == BLOCK[block], f"broke after {i} of {expected} attacks"
        state, _ = _interact(state, ATTACK, params)
    assert int(state.blocks[20, 6, 21]) == BLOCK["air"]


def test_broken_flower_drops_and_is_picked_up_only_near(hunt_cow):
    env, params = flat_world("harvest")
    blocks = flat_blocks()
    blocks[20, GROUND, 22] = BLOCK["red_flower"]
    state = scene(env, params, task_id=2, pitch=30.0, blocks=blocks)
    state, _ = _interact(state, ATTACK, params)
    assert int(state.blocks[20, GROUND, 22]) == BLOCK["air"]
    assert bool(state.drops.alive.any()) and int(state.drops.item[jnp.argmax(state.drops.alive)]) == ITEM["red_flower"]
    drops = jax.jit(update_drops)
    far = state.replace(agent=state.agent.replace(pos=jnp.array([20.5, GROUND, 18.0])))
    for _ in range(params.pickup_delay + 2):
        far, acquired = drops(far, params)
        assert not bool(acquired.any())
    near = far.replace(agent=far.agent.replace(pos=jnp.array([20.5, GROUND, 21.5])))
    near, acquired = drops(near, params)
    assert bool(acquired[ITEM["red_flower"]]) and int(near.agent.inventory[ITEM["red_flower"]]) == 1
    assert not bool(near.drops.alive.any())


def test_a_fresh_drop_waits_before_pick_up():
    env, params = flat_world("harvest")
    blocks = flat_blocks()
    blocks[20, GROUND, 21] = BLOCK["red_flower"]
    state = scene(env, params, task_id=2, pitch=60.0, blocks=blocks)
    state, _ = _interact(state, ATTACK, params)
    for _ in range(params.pickup_delay):
        state, acquired = update_drops(state, params)
        assert not bool(acquired.any())
    state, acquired = update_drops(state, params)
    assert bool(acquired[ITEM["red_flower"]])


def test_milk_shear_and_mushroom_cow():
    env, params = flat_world("harvest")
    state = scene(env, params, task_id=0, pitch=30.0, mobs=_in_front("cow"))  # milk a cow, bucket in hand
    state, events = _interact(state, USE, params)
    assert bool(events.acquired[ITEM["milk_bucket"]]) and int(state.agent.held_item) == ITEM["milk_bucket"]

    state = scene(env, params, task_id=1, pitch=30.0, mobs=_in_front("sheep"))  # shear a sheep
    state, _ = _interact(state, USE, params)
    assert bool(state.mobs.sheared[0]) and int(state.drops.item[jnp.argmax(state.drops.alive)]) == ITEM["wool"]
    again, _ = _interact(state, USE, params)
    assert int(again.drops.alive.sum()) == 1  # a sheared sheep gives no more wool

    env_u, params_u = flat_world("harvest_unseen")
    state = scene(env_u, params_u, task_id=1, pitch=30.0, mobs=_in_front("mushroom_cow"))
    state, _ = _interact(state, USE, params_u)
    assert int(state.drops.item[jnp.argmax(state.drops.alive)]) == ITEM["mushroom"]
    assert int(state.mobs.kind[0]) == MOB["cow"]  # as in Minecraft, a sheared mushroom cow is a cow


def test_bucket_fills_with_water():
    env, params = flat_world("harvest_unseen")
    blocks = flat_blocks()
    blocks[19:22, 4, 21:24] = BLOCK["water"]
    state = scene(env, params, task_id=0, pitch=30.0, blocks=blocks)
    state, events = _interact(state, USE, params)
    assert bool(events.acquired[ITEM["water_bucket"]]) and int(state.agent.held_item) == ITEM["water_bucket"]


def test_killing_another_instructions_target_fails_the_episode():
    env, params = flat_world("hunting")
    step = jax.jit(env.step_env)
    key = jax.random.PRNGKey(0)
    attack = jnp.array([MOVE["noop"], ATTACK])
    state = scene(env, params, task_id=0, pitch=30.0, mobs=_in_front("chicken"))  # hunt a cow; a chicken in front
    _, _, reward, terminated, truncated, info = step(key, state, attack, params)
    assert bool(info["failure"]) and not bool(info["success"]) and bool(terminated) and float(reward) == 0.0
    state = scene(env, params, task_id=3, pitch=30.0, mobs=_in_front("chicken"))  # hunt a chicken
    _, _, reward, terminated, _, info = step(key, state, attack, params)
    assert bool(info["success"]) and bool(terminated) and float(reward) == 100.0


def test_single_task_ignores_other_kills(hunt_cow, step_env):
    env, params = hunt_cow
    state = scene(env, params, pitch=30.0, mobs=_in_front("chicken"))  # hunt_cow places no chicken, but may see one
    _, _, reward, terminated, _, info = step_env(jax.random.PRNGKey(0), state, jnp.array([0, ATTACK]), params)
    assert not bool(terminated) and float(reward) == 0.0


def test_time_limit_truncates_exactly(hunt_cow, step_env):
    env, params = hunt_cow
    state = scene(env, params)
    limit = int(params.tasks.max_steps[0])
    assert limit == 200
    noop = jnp.array([MOVE["noop"], NOOP])
    for t in range(1, limit + 1):
        _, state, _, terminated, truncated, _ = step_env(jax.random.PRNGKey(t), state, noop, params)
        assert bool(truncated) == (t == limit) and not bool(terminated)


def _walk(step_env, params, state, moves):
    for i, m in enumerate(moves):
        _, state, *_ = step_env(jax.random.PRNGKey(i), state, jnp.array([m, NOOP]), params)
    return state


def test_walls_stop_the_agent_flush(hunt_cow, step_env):
    env, params = hunt_cow
    blocks = flat_blocks()
    blocks[:, GROUND:GROUND + 3, 23] = BLOCK["stone"]
    state = _walk(step_env, params, scene(env, params, blocks=blocks), [MOVE["forward"]] * 25)
    z = float(state.agent.pos[2])
    assert 23 - 0.3 - 0.01 < z < 23 - 0.3 + 1e-6  # flush against the wall, not through it
    assert float(state.agent.pos[0]) == pytest.approx(20.5)


def test_walking_speed_matches_minecraft(hunt_cow, step_env):
    env, params = hunt_cow
    state = _walk(step_env, params, scene(env, params), [MOVE["forward"]] * 10)
    assert float(state.agent.pos[2]) - 20.5 == pytest.approx(2.16, abs=1e-3)
    state = _walk(step_env, params, scene(env, params), [MOVE["sprint"]] * 10)
    assert float(state.agent.pos[2]) - 20.5 == pytest.approx(2.81, abs=1e-3)
    state = _walk(step_env, params, scene(env, params, yaw=90.0), [MOVE["forward"]] * 10)  # yaw 90 looks along -x
    assert float(state.agent.pos[0]) - 20.5 == pytest.approx(-2.16, abs=1e-3)


def test_animals_block_the_agent(hunt_cow, step_env):
    env, params = hunt_cow
    state = scene(env, params, mobs=_in_front("cow", 2.5))
    state = state.replace(mobs=state.mobs.replace(alive=state.mobs.alive))
    for i in range(15):
        _, state, *_ = step_env(jax.random.PRNGKey(i), state, jnp.array([MOVE["forward"], NOOP]), params)
        box_front = float(state.mobs.pos[0, 2]) - 0.45
        assert float(state.agent.pos[2]) + 0.3 <= box_front + 1e-4


def test_jump_climbs_one_block_not_two(hunt_cow, step_env):
    env, params = hunt_cow
    one = flat_blocks()
    one[:, GROUND, 22:] = BLOCK["dirt"]
    moves = [MOVE["forward"]] * 5 + [MOVE["jump"]] + [MOVE["forward"]] * 10 + [MOVE["noop"]] * 6
    state = _walk(step_env, params, scene(env, params, blocks=one), moves)
    assert float(state.agent.pos[1]) == pytest.approx(GROUND + 1) and float(state.agent.pos[2]) > 22.5
    two = flat_blocks()
    two[:, GROUND:GROUND + 2, 22:] = BLOCK["dirt"]
    state = _walk(step_env, params, scene(env, params, blocks=two), moves)
    assert float(state.agent.pos[1]) == pytest.approx(GROUND) and float(state.agent.pos[2]) < 22.0


def test_gravity_brings_the_agent_down(hunt_cow, step_env):
    env, params = hunt_cow
    state = _walk(step_env, params, scene(env, params, agent=(20.5, GROUND + 4.0, 20.5)), [MOVE["noop"]] * 20)
    assert float(state.agent.pos[1]) == pytest.approx(GROUND) and bool(state.agent.on_ground)


def test_camera_turns_in_30_degree_steps(hunt_cow, step_env):
    env, params = hunt_cow
    state = _walk(step_env, params, scene(env, params), [MOVE["yaw_right"]] * 3 + [MOVE["pitch_down"]] * 4)
    assert float(state.agent.yaw) == pytest.approx(90.0) and float(state.agent.pitch) == pytest.approx(90.0)


def test_same_key_same_trajectory_and_batching():
    env, params = make("hunt_cow", world_size=40, pool_size=2)

    def rollout(key):
        obs, state = env.reset(key, params)

        def body(state, k):
            k1, k2, k3 = jax.random.split(k, 3)
            action = jnp.stack([jax.random.randint(k1, (), 0, 12), jax.random.randint(k2, (), 0, 3)])
            obs, state, reward, term, trunc, info = env.step(k3, state, action, params)
            return state, (obs.gps, reward, info["target_distance"])

        return jax.lax.scan(body, state, jax.random.split(key, 30))

    run = jax.jit(jax.vmap(rollout))
    keys = jax.random.split(jax.random.PRNGKey(7), 3)
    (s1, out1), (s2, out2) = run(keys), run(keys)
    chex.assert_trees_all_equal(s1, s2)
    chex.assert_trees_all_equal(out1, out2)
    chex.assert_shape(out1[0], (3, 30, 3))
    chex.assert_shape(s1.blocks, (3, 40, 24, 40))
    assert not np.array_equal(np.asarray(out1[0][0]), np.asarray(out1[0][1]))  # different keys differ


def test_auto_reset_keeps_the_final_observation():
    env, params = flat_world("hunting")
    state = scene(env, params, task_id=3, pitch=30.0, mobs=_in_front("chicken"))
    obs, new_state, reward, terminated, truncated, info = jax.jit(env.step)(
        jax.random.PRNGKey(0), state, jnp.array([0, ATTACK]), params)
    assert bool(terminated) and int(new_state.step_count) == 0
    assert np.allclose(info["final_observation"].gps, np.asarray(state.agent.pos) / np.array([40, 12, 40]))
    chex.assert_trees_all_equal_shapes(obs, info["final_observation"])


def test_step_renders_the_next_state_once_and_the_final_frame_on_request():
    env, params = flat_world("hunting", render=True, image_height=6, image_width=8)
    state = scene(env, params, task_id=3, pitch=30.0, mobs=_in_front("chicken"))
    key, action = jax.random.PRNGKey(0), jnp.array([0, ATTACK])

    @jax.jit  # one program for all four calls: the renderer compiles once, not four times (or runs op by op)
    def calls(key, state, params):
        plain = env.step(key, state, action, params)
        final = env.step(key, state, action, params, final_rgb=True)
        return plain, final, env.observe(plain[1], params), env.step_env(jax.random.split(key)[0], state, action,
                                                                         params)

    (obs, new_state, *_, info), (obs2, _, *_, info2), shown, stepped = calls(key, state, params)
    assert int(new_state.step_count) == 0  # the chicken died: the shown frame is the reset state's
    np.testing.assert_array_equal(obs.rgb, shown.rgb)
    assert info["final_observation"].rgb is None
    np.testing.assert_array_equal(obs2.rgb, obs.rgb)
    np.testing.assert_array_equal(info2["final_observation"].rgb, stepped[0].rgb)
    assert not np.array_equal(info2["final_observation"].rgb, obs.rgb)  # the dead chicken's frame vs a new world


def test_observation_shapes(hunt_cow):
    env, params = hunt_cow
    obs = env.observe(scene(env, params), params)
    chex.assert_shape([obs.compass, obs.gps, obs.voxels], [(4,), (3,), (27,)])
    # the 3 x 3 x 3 voxels around the feet: the bottom layer is grass, the rest air
    assert np.all(np.asarray(obs.voxels).reshape(3, 3, 3)[:, 0] == BLOCK["grass"])
    assert np.all(np.asarray(obs.voxels).reshape(3, 3, 3)[:, 1:] == BLOCK["air"])


def test_target_distance_and_view(hunt_cow, step_env):
    env, params = hunt_cow
    state = scene(env, params, mobs=[("cow", (20.5, GROUND, 26.5))])
    _, _, _, _, _, info = step_env(jax.random.PRNGKey(0), state, jnp.array([0, NOOP]), params)
    assert float(info["target_distance"]) == pytest.approx(np.linalg.norm([0, 1.62 - 0.7, 6.0]), abs=0.1)
    assert bool(info["target_in_view"])
    behind = scene(env, params, yaw=180.0, mobs=[("cow", (20.5, GROUND, 26.5))])
    _, _, _, _, _, info = step_env(jax.random.PRNGKey(0), behind, jnp.array([0, NOOP]), params)
    assert not bool(info["target_in_view"])
    none = scene(env, params)
    _, _, _, _, _, info = step_env(jax.random.PRNGKey(0), none, jnp.array([0, NOOP]), params)
    assert np.isinf(float(info["target_distance"])) and not bool(info["target_in_view"])


def test_bad_names_are_refused():
    with pytest.raises(ValueError, match="unknown task 'hunt_dragon'.*hunt_cow"):
        make("hunt_dragon")
    with pytest.raises(ValueError, match="unknown override.*'wrold_size'.*world_size"):
        make("hunt_cow", wrold_size=32)
    with pytest.raises(ValueError, match="world_size=8"):
        make("hunt_cow", world_size=8)


def test_every_task_has_its_instruction_text():
    texts = {i.text for ins in TASKS.values() for i in ins}
    for expected in ("hunt a cow", "hunt a mushroom cow", "milk a cow", "shear a sheep", "chop a tree",
                     "harvest a flower", "harvest leaves", "harvest water", "shear a mushroom cow", "collect sand",
                     "collect dirt", "hunt a llama"):
        assert expected in texts
    assert len(TASKS["hunting"]) == len(TASKS["harvest_unseen"]) == 4


def test_one_draw_is_carved_into_independent_ranges():
    from copl_jax.world.draws import integers, scaled, uniforms

    a, b = uniforms(jax.random.PRNGKey(3), (4,), (2, 3))
    chex.assert_shape(a, (4,))
    chex.assert_shape(b, (2, 3))
    both = np.concatenate([np.asarray(a), np.asarray(b).ravel()])
    assert ((both >= 0) & (both < 1)).all() and len(np.unique(both)) == both.size
    edge = jnp.array([0.0, 0.5, np.nextafter(np.float32(1), np.float32(0))], jnp.float32)
    np.testing.assert_array_equal(integers(edge, 2, 5), [2, 3, 4])
    for n in (7, 1000, (1 << 25) - 1, (1 << 26) + 3):  # float32 u * n may round up to n: never returned
        got = np.asarray(integers(edge, 0, jnp.int32(n)))
        assert got[0] == 0 and n - 1 - n // 1000 <= got[-1] <= n - 1
    np.testing.assert_allclose(scaled(edge[:2], -25.0, 25.0), [-25.0, 0.0])
    counts = np.bincount(np.asarray(integers(uniforms(jax.random.PRNGKey(4), (70_000,))[0], 0, 7)), minlength=7)
    assert counts.shape == (7,) and np.abs(counts / 10_000 - 1).max() < 0.05


def test_resets_cover_every_task_yaw_and_world():
    env, params = make("hunting", pool_size=4, world_size=40)
    states = jax.vmap(env.reset_state, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(0), 1200), params)
    tasks = np.bincount(np.asarray(states.task_id), minlength=params.num_tasks)
    assert tasks.shape == (params.num_tasks,) and np.abs(tasks / (1200 / params.num_tasks) - 1).max() < 0.2
    assert len(np.unique(np.round(np.asarray(states.agent.yaw), 3))) == 12
    heading = np.asarray(states.mobs.heading)
    assert ((heading >= 0) & (heading < 360)).all() and heading.std() > 90  # uniform on [0, 360): sd 104
    world = np.asarray(states.blocks).reshape(1200, -1)
    assert len({w.tobytes() for w in world}) == params.terrain.shape[0] * params.terrain.shape[1]  # every pool world
