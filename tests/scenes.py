"""Hand-built worlds for renderer tests and images: a blocks grid, the agent and its animals and drops.

``make_state`` fills every WorldState field; ``make_params`` gives EnvParams whose terrain/task arrays are tiny
placeholders (the renderer reads only the static image fields).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from copl_jax.world.blocks import BLOCK, ITEM, NUM_ITEMS
from copl_jax.world.mob_types import MOB, NUM_MOB_KINDS
from copl_jax.world.state import AgentState, DropState, EnvParams, MobState, TaskTable, WorldState

EYE = 1.62


def flat_world(shape=(32, 16, 32), ground: int = 4, top: str = "grass") -> np.ndarray:
    """uint8[X, Y, Z]: bedrock at y = 0, stone, dirt, one layer of ``top`` at y = ground - 1, air above."""
    blocks = np.zeros(shape, np.uint8)
    blocks[:, 0] = BLOCK["bedrock"]
    blocks[:, 1 : ground - 2] = BLOCK["stone"]
    blocks[:, max(ground - 2, 1) : ground - 1] = BLOCK["dirt"]
    blocks[:, ground - 1] = BLOCK[top]
    return blocks


def make_state(
    blocks: np.ndarray,
    agent_pos: Sequence[float],
    yaw: float = 0.0,
    pitch: float = 0.0,
    mobs: Sequence[tuple] = (),
    drops: Sequence[tuple] = (),
    num_mobs: int = 4,
    num_drops: int = 2,
) -> WorldState:
    """A WorldState. mobs: (kind name, (x, y, z) feet, heading deg[, sheared[, alive]]); drops: (item name, centre)."""
    kind = np.full(num_mobs, -1, np.int32)
    pos = np.zeros((num_mobs, 3), np.float32)
    heading = np.zeros(num_mobs, np.float32)
    alive = np.zeros(num_mobs, bool)
    sheared = np.zeros(num_mobs, bool)
    for i, spec in enumerate(mobs):
        name, p, h, *rest = spec
        kind[i], pos[i], heading[i] = MOB[name], p, h
        sheared[i] = rest[0] if len(rest) > 0 else False
        alive[i] = rest[1] if len(rest) > 1 else True
    item = np.zeros(num_drops, np.int32)
    dpos = np.zeros((num_drops, 3), np.float32)
    dalive = np.zeros(num_drops, bool)
    for i, (name, p) in enumerate(drops):
        item[i], dpos[i], dalive[i] = ITEM[name], p, True
    agent = AgentState(
        pos=jnp.asarray(agent_pos, jnp.float32),
        vel_y=jnp.float32(0.0),
        yaw=jnp.float32(yaw),
        pitch=jnp.float32(pitch),
        on_ground=jnp.bool_(True),
        health=jnp.float32(20.0),
        held_item=jnp.int32(0),
        inventory=jnp.zeros((NUM_ITEMS,), jnp.int32),
    )
    mob_state = MobState(
        kind=jnp.asarray(kind),
        pos=jnp.asarray(pos),
        heading=jnp.asarray(heading),
        health=jnp.full((num_mobs,), 10.0, jnp.float32),
        hurt_timer=jnp.zeros((num_mobs,), jnp.int32),
        panic_timer=jnp.zeros((num_mobs,), jnp.int32),
        wander_timer=jnp.zeros((num_mobs,), jnp.int32),
        alive=jnp.asarray(alive),
        sheared=jnp.asarray(sheared),
    )
    drop_state = DropState(
        item=jnp.asarray(item), pos=jnp.asarray(dpos), age=jnp.zeros((num_drops,), jnp.int32), alive=jnp.asarray(dalive)
    )
    return WorldState(
        blocks=jnp.asarray(blocks, jnp.uint8),
        agent=agent,
        mobs=mob_state,
        drops=drop_state,
        mining_block=jnp.full((3,), -1, jnp.int32),
        mining_progress=jnp.int32(0),
        prev_action=jnp.zeros((2,), jnp.int32),
        step_count=jnp.int32(0),
        task_id=jnp.int32(0),
        biome=jnp.int32(0),
    )


def make_params(
    height: int = 20, width: int = 32, fov: float = 70.0, view: float = 24.0, num_mobs: int = 4
) -> EnvParams:
    """EnvParams with placeholder terrain and a one-row task table (only the image fields matter to the renderer)."""
    # Only the shapes' ranks matter; any field the task table grows later gets an int32[1] zero.
    known = {
        "spawn_kinds": jnp.full((1, num_mobs), -1, jnp.int32),
        "fail_mobs": jnp.zeros((1, NUM_MOB_KINDS), bool),
        "fail_items": jnp.zeros((1, NUM_ITEMS), bool),
        "spawn_range": jnp.zeros((1,), jnp.float32),
        "max_steps": jnp.full((1,), 100, jnp.int32),
    }
    tasks = TaskTable(**{f.name: known.get(f.name, jnp.zeros((1,), jnp.int32)) for f in dataclasses.fields(TaskTable)})
    return EnvParams(
        terrain=jnp.zeros((1, 1, 1, 1, 1), jnp.uint8),
        spawn_columns=jnp.zeros((1, 1, 1, 2), jnp.int32),
        ground_height=jnp.zeros((1, 1, 1, 1), jnp.int32),
        spawnable=jnp.zeros((1, 1, 1, 1), bool),
        tasks=tasks,
        render=True,
        image_height=height,
        image_width=width,
        vertical_fov=fov,
        view_distance=view,
    )
