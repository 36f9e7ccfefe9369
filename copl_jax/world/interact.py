"""Attack and use along the crosshair, block breaking, dropped items and picking them up.

Every rule reads a table: damage by held item, breaking steps by block and held item, what a bucket or shears
gets from a mob or block. Events come back as per-kind kill flags and per-item acquisition flags.
"""

from __future__ import annotations

import chex
import jax.numpy as jnp
from flax import struct

from copl_jax.world.blocks import (
    BLOCK,
    BLOCK_CROSS_PLANT,
    BLOCK_DROP,
    BLOCK_NEEDS_TOOL,
    BLOCK_SHEAR_DROP,
    BLOCK_SOLID,
    BREAK_STEPS,
    ITEM,
    ITEM_ATTACK_DAMAGE,
    ITEM_TOOL_CLASS,
    NUM_ITEMS,
    TOOL_CLASS,
)
from copl_jax.world.mob_types import (
    HURT_COOLDOWN_STEPS,
    MOB_MILK_ITEM,
    MOB_SHEAR_ITEM,
    MOB_SHEARED_KIND,
    NUM_MOB_KINDS,
    PANIC_STEPS,
)
from copl_jax.world.physics import HALF_WIDTH, HEIGHT, INTERACT
from copl_jax.world.raycast import EYE_HEIGHT, CrosshairTarget, block_at, crosshair_target, forward_vector, yaw_towards
from copl_jax.world.state import DropState, EnvParams, WorldState

DROP_HALF = 0.125  # dropped items are small cubes
DROP_FALL = 0.2  # blocks per tick
PICKUP_REACH = (1.0, 0.5)  # Minecraft grows the player's box by 1 sideways and 0.5 up/down to pick items up


@struct.dataclass
class Events:
    killed: chex.Array  # bool[NUM_MOB_KINDS], a mob of this kind died this step
    acquired: chex.Array  # bool[NUM_ITEMS], an item of this kind entered the inventory this step


def no_events() -> Events:
    return Events(jnp.zeros(NUM_MOB_KINDS, bool), jnp.zeros(NUM_ITEMS, bool))


def crosshair(state: WorldState, params: EnvParams) -> CrosshairTarget:
    """What the agent's centre ray points at now."""
    agent = state.agent
    eye = agent.pos + jnp.array([0.0, EYE_HEIGHT, 0.0])
    return crosshair_target(state.blocks, eye, forward_vector(agent.yaw, agent.pitch), state.mobs.kind,
                            state.mobs.pos, state.mobs.alive, params.reach_mob, params.reach_block)


def spawn_drop(drops: DropState, item: chex.Array, pos: chex.Array, when: chex.Array) -> DropState:
    """Put ``item`` at ``pos`` in a free drop slot (or the oldest one) if ``when`` and the item is real."""
    when = when & (item != ITEM["none"])
    slot = jnp.argmax(jnp.where(drops.alive, drops.age, jnp.iinfo(jnp.int32).max))
    one = (jnp.arange(drops.item.shape[0]) == slot) & when
    return DropState(
        item=jnp.where(one, item, drops.item),
        pos=jnp.where(one[:, None], pos[None], drops.pos),
        age=jnp.where(one, 0, drops.age),
        alive=drops.alive | one,
    )


def interact(state: WorldState, action_interact: chex.Array, params: EnvParams) -> tuple[WorldState, Events]:
    """Apply attack or use along the crosshair."""
    target = crosshair(state, params)
    agent, mobs = state.agent, state.mobs
    held = agent.held_item
    attack = action_interact == INTERACT["attack"]
    use = action_interact == INTERACT["use"]
    n = mobs.kind.shape[0]
    on_mob = (jnp.arange(n) == target.mob) & (target.mob >= 0)

    # ---- attack a mob: damage unless it is still invulnerable from the last hit; hurt mobs flee
    hit = on_mob & attack & (mobs.hurt_timer == 0)
    health = mobs.health - jnp.where(hit, ITEM_ATTACK_DAMAGE[held], 0.0)
    dies = hit & (health <= 0.0)
    killed = jnp.zeros(NUM_MOB_KINDS, bool).at[mobs.kind].max(dies)
    away = yaw_towards(mobs.pos[:, 0] - agent.pos[0], mobs.pos[:, 2] - agent.pos[2])
    mobs = mobs.replace(
        health=health,
        alive=mobs.alive & ~dies,
        hurt_timer=jnp.where(hit, HURT_COOLDOWN_STEPS, mobs.hurt_timer),
        panic_timer=jnp.where(hit, PANIC_STEPS, mobs.panic_timer),
        heading=jnp.where(hit, away, mobs.heading),
    )

    # ---- use on a mob: milk with an empty bucket, shear with shears
    mob_kind = mobs.kind[jnp.maximum(target.mob, 0)]
    mob_sheared = mobs.sheared[jnp.maximum(target.mob, 0)]
    mob_pos = mobs.pos[jnp.maximum(target.mob, 0)]
    milk_item = MOB_MILK_ITEM[mob_kind]
    milks = use & (target.mob >= 0) & (held == ITEM["bucket"]) & (milk_item != ITEM["none"])
    shear_item = MOB_SHEAR_ITEM[mob_kind]
    shears_mob = use & (target.mob >= 0) & (held == ITEM["shears"]) & (shear_item != ITEM["none"]) & ~mob_sheared
    mobs = mobs.replace(
        sheared=mobs.sheared | (on_mob & shears_mob),
        kind=jnp.where(on_mob & shears_mob, MOB_SHEARED_KIND[mobs.kind], mobs.kind),
    )

    # ---- use on water with an empty bucket (water is an endless source here, as a river would be)
    fills = use & target.water & (held == ITEM["bucket"]) & ~milks
    bucket_item = jnp.where(milks, ITEM["milk_bucket"], ITEM["water_bucket"])
    fills_bucket = milks | fills
    held = jnp.where(fills_bucket, bucket_item, held)

    # ---- attack a block: consecutive attacks on the same block break it after BREAK_STEPS[block, held]
    on_block = (target.block_cell[0] >= 0) & (target.mob < 0)
    mining = attack & on_block
    same = jnp.all(target.block_cell == state.mining_block)
    progress = jnp.where(mining, jnp.where(same, state.mining_progress + 1, 1), 0)
    breaks = mining & (progress >= BREAK_STEPS[target.block, agent.held_item])
    right_tool = ITEM_TOOL_CLASS[agent.held_item] == TOOL_CLASS["pickaxe"]
    break_drop = jnp.where(BLOCK_NEEDS_TOOL[target.block] & ~right_tool, ITEM["none"], BLOCK_DROP[target.block])

    # ---- use shears on a block (leaves): the block comes off as an item
    shear_block_item = BLOCK_SHEAR_DROP[target.block]
    shears_block = use & on_block & (agent.held_item == ITEM["shears"]) & (shear_block_item != ITEM["none"])
    removes = breaks | shears_block
    cell = jnp.maximum(target.block_cell, 0)
    blocks = state.blocks.at[cell[0], cell[1], cell[2]].set(
        jnp.where(removes, BLOCK["air"], state.blocks[cell[0], cell[1], cell[2]]).astype(jnp.uint8))
    # a plant standing on a removed block loses its support and goes too
    above = cell + jnp.array([0, 1, 0])
    above_block = block_at(blocks, above)
    pops = removes & BLOCK_CROSS_PLANT[above_block] & (above[1] < blocks.shape[1])
    ac = jnp.minimum(above, jnp.array(blocks.shape) - 1)
    blocks = blocks.at[ac[0], ac[1], ac[2]].set(jnp.where(pops, BLOCK["air"], blocks[ac[0], ac[1], ac[2]]).astype(
        jnp.uint8))

    drops = state.drops
    cell_centre = cell.astype(jnp.float32) + 0.5
    drops = spawn_drop(drops, jnp.where(breaks, break_drop, shear_block_item), cell_centre, removes)
    drops = spawn_drop(drops, shear_item, mob_pos + jnp.array([0.0, 0.5, 0.0]), shears_mob)

    acquired = jnp.zeros(NUM_ITEMS, bool).at[bucket_item].max(fills_bucket)
    inventory = agent.inventory.at[bucket_item].add(fills_bucket.astype(jnp.int32))
    state = state.replace(
        blocks=blocks,
        mobs=mobs,
        drops=drops,
        agent=agent.replace(held_item=held, inventory=inventory),
        mining_block=jnp.where(mining & ~breaks, target.block_cell, -1),
        mining_progress=jnp.where(breaks, 0, progress),
    )
    return state, Events(killed=killed, acquired=acquired)


def update_drops(state: WorldState, params: EnvParams) -> tuple[WorldState, chex.Array]:
    """Drops fall onto solid ground; the player picks up those it touches. Returns acquired flags bool[NUM_ITEMS]."""
    drops, agent = state.drops, state.agent
    below = jnp.floor(drops.pos - jnp.array([0.0, DROP_HALF + 1e-3, 0.0])).astype(jnp.int32)
    resting = BLOCK_SOLID[block_at(state.blocks, below, outside=BLOCK["bedrock"])]
    fallen_y = drops.pos[:, 1] - DROP_FALL
    floor_cell = jnp.floor(fallen_y - DROP_HALF).astype(jnp.int32)
    floor_solid = BLOCK_SOLID[block_at(state.blocks, below.at[:, 1].set(floor_cell), outside=BLOCK["bedrock"])]
    landed_y = jnp.where(floor_solid, floor_cell + 1.0 + DROP_HALF, fallen_y)
    y = jnp.where(resting, drops.pos[:, 1], landed_y)
    pos = drops.pos.at[:, 1].set(y)

    reach_side, reach_up = PICKUP_REACH
    dx = jnp.abs(pos[:, [0, 2]] - agent.pos[jnp.array([0, 2])])
    side_ok = jnp.all(dx < HALF_WIDTH + reach_side + DROP_HALF, axis=-1)
    up_ok = (pos[:, 1] + DROP_HALF > agent.pos[1] - reach_up) & (pos[:, 1] - DROP_HALF < agent.pos[1] + HEIGHT +
                                                                   reach_up)
    picked = drops.alive & (drops.age >= params.pickup_delay) & side_ok & up_ok
    acquired = jnp.zeros(NUM_ITEMS, bool).at[drops.item].max(picked)
    counts = jnp.zeros(NUM_ITEMS, jnp.int32).at[drops.item].add(picked.astype(jnp.int32))
    drops = drops.replace(pos=pos, age=drops.age + 1, alive=drops.alive & ~picked)
    agent = agent.replace(inventory=agent.inventory + counts)
    return state.replace(drops=drops, agent=agent), acquired
