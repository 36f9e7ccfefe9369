"""Animal behaviour: wander, flee when hurt, step up one block, avoid water, fall, never walk into the player.

All mobs update together as arrays; per-kind differences come from the tables in ``mob_types``.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp

from copl_jax.world.blocks import BLOCK, BLOCK_SOLID
from copl_jax.world.draws import integers, scaled
from copl_jax.world.mob_types import (
    MOB_FLEE_SPEED,
    MOB_HEIGHT,
    MOB_WANDER_SPEED,
    MOB_WIDTH,
    WANDER_MAX_STEPS,
    WANDER_MIN_STEPS,
    WANDER_START_PROB,
)
from copl_jax.world.physics import HALF_WIDTH, HEIGHT
from copl_jax.world.raycast import block_at, heading_vector, yaw_towards
from copl_jax.world.state import MobState

FLEE_JITTER = 25.0  # degrees of random swerve per step while fleeing


def _passable(block: chex.Array) -> chex.Array:
    return ~BLOCK_SOLID[block] & (block != BLOCK["water"])


def update_mobs(key: chex.Array, mobs: MobState, blocks: chex.Array, agent_pos: chex.Array) -> MobState:
    """One tick for every mob slot."""
    n = mobs.kind.shape[0]
    u_start, u_heading, u_len, u_jitter, u_turn = jax.random.uniform(key, (5, n))  # one hash for the tick
    panicking = mobs.panic_timer > 0

    # idle animals sometimes start a walk in a random direction
    start = (mobs.wander_timer == 0) & ~panicking & (u_start < WANDER_START_PROB)
    new_heading = scaled(u_heading, 0.0, 360.0)
    walk_len = integers(u_len, WANDER_MIN_STEPS, WANDER_MAX_STEPS + 1)
    heading = jnp.where(start, new_heading, mobs.heading)
    wander_timer = jnp.where(start, walk_len, jnp.maximum(mobs.wander_timer - 1, 0))

    # hurt animals run away from the player, swerving
    away = yaw_towards(mobs.pos[:, 0] - agent_pos[0], mobs.pos[:, 2] - agent_pos[2])
    jitter = scaled(u_jitter, -FLEE_JITTER, FLEE_JITTER)
    heading = jnp.where(panicking, away + jitter, heading)
    speed = jnp.where(panicking, MOB_FLEE_SPEED[mobs.kind], jnp.where(wander_timer > 0, MOB_WANDER_SPEED[mobs.kind],
                                                                      0.0))
    speed = jnp.where(mobs.alive, speed, 0.0)

    direction = heading_vector(heading)  # [N, 2]
    step = direction * speed[:, None]
    new_xz = mobs.pos[:, [0, 2]] + step
    half = MOB_WIDTH[mobs.kind] / 2
    probe_xz = new_xz + direction * half[:, None]  # the leading edge
    feet_y = jnp.floor(mobs.pos[:, 1] + 1e-3).astype(jnp.int32)

    def cell(xz, dy):
        c = jnp.stack([jnp.floor(xz[:, 0]).astype(jnp.int32), feet_y + dy, jnp.floor(xz[:, 1]).astype(jnp.int32)], -1)
        return block_at(blocks, c, outside=BLOCK["bedrock"])

    head_room = jnp.ceil(MOB_HEIGHT[mobs.kind]).astype(jnp.int32)
    feet_free = _passable(cell(probe_xz, 0))
    above_free = _passable(cell(probe_xz, 1)) & (_passable(cell(probe_xz, 2)) | (head_room < 2))
    step_up_free = _passable(cell(probe_xz, 1 + head_room)) | (head_room < 1)
    ground_below = cell(probe_xz, -1)
    no_water_ahead = ground_below != BLOCK["water"]
    can_walk = feet_free & above_free & no_water_ahead
    can_climb = ~feet_free & BLOCK_SOLID[cell(probe_xz, 0)] & above_free & step_up_free
    # never into the player
    agent_gap = jnp.maximum(jnp.abs(new_xz - agent_pos[jnp.array([0, 2])]) - (half[:, None] + HALF_WIDTH), 0.0)
    vertical_overlap = (mobs.pos[:, 1] < agent_pos[1] + HEIGHT) & (mobs.pos[:, 1] + MOB_HEIGHT[mobs.kind] >
                                                                     agent_pos[1])
    into_player = jnp.all(agent_gap <= 0.0, axis=-1) & vertical_overlap
    moves = (can_walk | can_climb) & ~into_player & (speed > 0)
    size = jnp.array(blocks.shape, jnp.float32)
    new_xz = jnp.clip(new_xz, 1.0, jnp.stack([size[0] - 1.0, size[2] - 1.0]))
    xz = jnp.where(moves[:, None], new_xz, mobs.pos[:, [0, 2]])
    y = mobs.pos[:, 1] + jnp.where(moves & can_climb, 1.0, 0.0)
    # blocked walkers turn around at random
    blocked = (speed > 0) & ~moves
    heading = jnp.where(blocked, scaled(u_turn, 0.0, 360.0), heading)

    # fall one block per tick onto whatever is below
    below = block_at(blocks, jnp.stack([jnp.floor(xz[:, 0]).astype(jnp.int32), jnp.floor(y + 1e-3).astype(jnp.int32)
                                        - 1, jnp.floor(xz[:, 1]).astype(jnp.int32)], -1), outside=BLOCK["bedrock"])
    y = jnp.where(BLOCK_SOLID[below], y, y - 1.0)
    pos = jnp.stack([xz[:, 0], y, xz[:, 1]], axis=-1)
    return mobs.replace(
        pos=jnp.where(mobs.alive[:, None], pos, mobs.pos),
        heading=jnp.mod(heading, 360.0),
        wander_timer=wander_timer,
        panic_timer=jnp.maximum(mobs.panic_timer - 1, 0),
        hurt_timer=jnp.maximum(mobs.hurt_timer - 1, 0),
    )
