"""Hand-built scenes for the world's tests: a flat grass world and helpers to place things in it."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from copl_jax.world.blocks import BLOCK
from copl_jax.world.env import VoxelWorld
from copl_jax.world.mob_types import MOB, MOB_HEALTH
from copl_jax.world.state import EnvParams, WorldState
from copl_jax.world.tasks import TASKS, build_task_table

SIZE, HEIGHT = 40, 12
GROUND = 5  # first free cell above the grass


def flat_blocks() -> np.ndarray:
    blocks = np.zeros((SIZE, HEIGHT, SIZE), np.uint8)
    blocks[:, 0] = BLOCK["bedrock"]
    blocks[:, 1:3] = BLOCK["stone"]
    blocks[:, 3] = BLOCK["dirt"]
    blocks[:, 4] = BLOCK["grass"]
    return blocks


def flat_world(task: str, **fields) -> tuple[VoxelWorld, EnvParams]:
    """The env of ``task`` on one flat grass world (no terrain generation: fast to build)."""
    instructions = TASKS[task]
    table, biomes = build_task_table(instructions, 8)
    slots = len(biomes)
    blocks = np.broadcast_to(flat_blocks(), (slots, 1) + flat_blocks().shape).copy()
    params = EnvParams(
        terrain=jnp.asarray(blocks),
        spawn_columns=jnp.full((slots, 1, 4, 2), SIZE // 2, jnp.int32),
        ground_height=jnp.full((slots, 1, SIZE, SIZE), GROUND, jnp.int32),
        spawnable=jnp.ones((slots, 1, SIZE, SIZE), bool),
        tasks=jax.tree.map(jnp.asarray, table),
        **fields,
    )
    return VoxelWorld(instructions, task), params


def scene(env: VoxelWorld, params: EnvParams, *, task_id: int = 0, agent=(20.5, GROUND, 20.5), yaw=0.0, pitch=0.0,
          mobs=(), blocks=None) -> WorldState:
    """A state with the agent at ``agent`` looking (yaw, pitch) and ``mobs`` = [(kind name, (x, y, z)), ...]."""
    state = env.reset_state(jax.random.PRNGKey(0), params)
    n = state.mobs.kind.shape[0]
    kinds = np.zeros(n, np.int32)
    pos = np.zeros((n, 3), np.float32)
    alive = np.zeros(n, bool)
    for i, (name, p) in enumerate(mobs):
        kinds[i], pos[i], alive[i] = MOB[name], p, True
    m = state.mobs.replace(
        kind=jnp.asarray(kinds), pos=jnp.asarray(pos), alive=jnp.asarray(alive),
        health=jnp.asarray(np.asarray(MOB_HEALTH)[kinds]), heading=jnp.zeros(n), hurt_timer=jnp.zeros(n, jnp.int32),
        panic_timer=jnp.zeros(n, jnp.int32), wander_timer=jnp.zeros(n, jnp.int32), sheared=jnp.zeros(n, bool))
    agent = state.agent.replace(pos=jnp.asarray(agent, jnp.float32), yaw=jnp.float32(yaw), pitch=jnp.float32(pitch),
                                held_item=params.tasks.held_item[task_id])
    state = state.replace(agent=agent, mobs=m, task_id=jnp.int32(task_id), biome=params.tasks.biome[task_id])
    if blocks is not None:
        state = state.replace(blocks=jnp.asarray(blocks))
    return state
