"""A privileged scripted player: walks to the nearest target, aims the crosshair at it and attacks or uses.

It reads the world state directly (target positions, what the crosshair meets), so it is an upper bound that proves
every task solvable, not a baseline.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp

from copl_jax.world.blocks import BLOCK, BLOCK_DROP, BLOCK_SHEAR_DROP, BLOCK_SOLID, ITEM
from copl_jax.world.interact import crosshair
from copl_jax.world.mob_types import MOB_WIDTH
from copl_jax.world.physics import ACTION_DIMS, CAMERA_STEP, INTERACT, MOVE
from copl_jax.world.raycast import EYE_HEIGHT, block_at, yaw_towards
from copl_jax.world.state import EnvParams, WorldState
from copl_jax.world.targets import nearest_target, valid_target_mobs

YAW_TOLERANCE = 20.0  # degrees off the target's bearing before turning
LATERAL_TOLERANCE = 0.3  # blocks off the line of sight before side-stepping, close up
STUCK_NOISE = 0.05  # chance of a random movement each step, to get out of corners


def _with_pitch(state: WorldState, delta: float) -> WorldState:
    agent = state.agent
    return state.replace(agent=agent.replace(pitch=jnp.clip(agent.pitch + delta, -90.0, 90.0)))


def _aims_at_target(state: WorldState, params: EnvParams) -> chex.Array:
    """True if acting now along the crosshair would get the task's target (never a failing one)."""
    tasks, t = params.tasks, state.task_id
    hit = crosshair(state, params)
    item = tasks.target_item[t]
    use = tasks.interaction[t] == INTERACT["use"]
    valid = valid_target_mobs(state, params)
    mob_ok = (hit.mob >= 0) & valid[jnp.maximum(hit.mob, 0)]
    above = block_at(state.blocks, hit.block_cell + jnp.array([0, 1, 0]))
    gives = jnp.where(use, BLOCK_SHEAR_DROP[hit.block], BLOCK_DROP[hit.block])
    block_ok = (hit.block_cell[0] >= 0) & (item >= 0) & (gives == item) & (above != BLOCK["water"])
    water_ok = hit.water & (item == ITEM["water_bucket"])
    return mob_ok | block_ok | water_ok


def act(key: chex.PRNGKey, state: WorldState, params: EnvParams) -> chex.Array:
    """The expert's action int32[2] (movement, interaction) for ``state``."""
    k_noise, k_move = jax.random.split(key)
    tasks, t = params.tasks, state.task_id
    agent = state.agent
    interaction = tasks.interaction[t]

    # 1. act if the crosshair already meets the target, or would after one pitch step
    aim_now = _aims_at_target(state, params)
    aim_down = _aims_at_target(_with_pitch(state, CAMERA_STEP), params)
    aim_up = _aims_at_target(_with_pitch(state, -CAMERA_STEP), params)

    # 2. otherwise walk: to a dropped target item if there is one, else to the nearest target
    drops = state.drops
    item = tasks.target_item[t]
    drop_ok = drops.alive & (drops.item == item) & (item >= 0)
    drop_d = jnp.where(drop_ok, jnp.linalg.norm(drops.pos - agent.pos, axis=-1), jnp.inf)
    best_drop = jnp.argmin(drop_d)
    has_drop = jnp.isfinite(drop_d[best_drop])
    target = nearest_target(state, params)
    goal = jnp.where(has_drop, drops.pos[best_drop], target.point)
    has_goal = has_drop | jnp.isfinite(target.distance)

    delta = goal - agent.pos
    horizontal = jnp.linalg.norm(delta[jnp.array([0, 2])])
    bearing_error = jnp.mod(yaw_towards(delta[0], delta[2]) - agent.yaw + 180.0, 360.0) - 180.0
    yaw_r = jnp.deg2rad(agent.yaw)
    lateral = -jnp.cos(yaw_r) * delta[0] - jnp.sin(yaw_r) * delta[2]  # > 0: goal to the right
    mob_half = jnp.where(target.mob >= 0, MOB_WIDTH[state.mobs.kind[jnp.maximum(target.mob, 0)]] / 2, 0.0)
    stop = jnp.where(has_drop, 0.0, 1.4 + mob_half)
    eye_y = agent.pos[1] + EYE_HEIGHT
    wanted_pitch = jnp.rad2deg(jnp.arctan2(eye_y - goal[1], jnp.maximum(horizontal, 1e-3)))

    turn = jnp.where(bearing_error > 0, MOVE["yaw_right"], MOVE["yaw_left"])
    strafe = jnp.where(lateral > 0, MOVE["right"], MOVE["left"])
    walk = jnp.where(horizontal > 4.0, MOVE["sprint"], MOVE["forward"])
    tilt = jnp.where(wanted_pitch > agent.pitch, MOVE["pitch_down"], MOVE["pitch_up"])
    near = horizontal <= stop
    move = jnp.where(
        jnp.abs(bearing_error) > YAW_TOLERANCE,
        turn,
        jnp.where(
            (horizontal < 5.0) & (jnp.abs(lateral) > jnp.where(near, LATERAL_TOLERANCE, 2 * LATERAL_TOLERANCE))
            & ~has_drop,
            strafe,
            jnp.where(~near, walk, jnp.where(jnp.abs(wanted_pitch - agent.pitch) > 15.0, tilt, MOVE["back"])),
        ),
    )
    # jump onto a one-block step ahead (or swim up out of water)
    ahead = agent.pos + 0.6 * jnp.array([-jnp.sin(yaw_r), 0.0, jnp.cos(yaw_r)])
    feet_ahead = BLOCK_SOLID[block_at(state.blocks, jnp.floor(ahead).astype(jnp.int32))]
    in_water = block_at(state.blocks, jnp.floor(agent.pos + jnp.array([0.0, 0.1, 0.0])).astype(jnp.int32)) == BLOCK[
        "water"]
    walking = (move == MOVE["forward"]) | (move == MOVE["sprint"])
    move = jnp.where(walking & ((feet_ahead & agent.on_ground) | in_water), MOVE["jump"], move)
    move = jnp.where(has_goal, move, jnp.where(jax.random.uniform(k_move) < 0.5, MOVE["forward"], MOVE["yaw_right"]))
    noise = jax.random.uniform(k_noise) < STUCK_NOISE
    move = jnp.where(noise, jax.random.randint(k_move, (), 1, 6), move)

    # aiming wins over walking: pitch and act in the same step (the camera turns before the interaction)
    move = jnp.where(aim_now, jnp.where(walking & (horizontal > 1.2 + mob_half), move, MOVE["noop"]), move)
    move = jnp.where(~aim_now & aim_down, MOVE["pitch_down"], move)
    move = jnp.where(~aim_now & ~aim_down & aim_up, MOVE["pitch_up"], move)
    acting = aim_now | aim_down | aim_up
    return jnp.stack([move, jnp.where(acting, interaction, INTERACT["noop"])]).astype(jnp.int32)


def random_act(key: chex.PRNGKey, state: WorldState, params: EnvParams) -> chex.Array:
    """A uniform random action over MultiDiscrete [12, 3], for comparison."""
    del state, params
    k1, k2 = jax.random.split(key)
    return jnp.stack([jax.random.randint(k1, (), 0, ACTION_DIMS[0]), jax.random.randint(k2, (), 0, ACTION_DIMS[1])])
