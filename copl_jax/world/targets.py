"""Privileged queries about the task's target: where the nearest one is and whether the agent can see it.

Used for ``info`` (``target_distance``, ``target_in_view``) and by the scripted expert; never by the policy.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
from flax import struct

from copl_jax.world.blocks import BLOCK, BLOCK_SOLID
from copl_jax.world.mob_types import MOB_HEIGHT
from copl_jax.world.raycast import EYE_HEIGHT, clear_sight, forward_vector, right_vector
from copl_jax.world.state import EnvParams, WorldState

# Block targets are searched in a window around the agent (the whole grid would cost more than the step).
SEARCH_RADIUS = 10  # horizontal, blocks
SEARCH_HEIGHT = (-4, 7)  # below and above the feet cell


@struct.dataclass
class TargetQuery:
    point: chex.Array  # float32[3], centre of the nearest target (mob box centre or block centre)
    distance: chex.Array  # float32[], from the eyes; inf when there is none
    mob: chex.Array  # int32[], its mob slot, -1 for a block target or none
    cell: chex.Array  # int32[3], its cell for a block target (-1s otherwise)
    in_view: chex.Array  # bool[], inside the camera frustum with a clear line of sight


def target_mob_kind(state: WorldState, params: EnvParams) -> chex.Array:
    """The animal kind the agent must reach for this instruction (-1 for block targets)."""
    t = state.task_id
    return jnp.where(params.tasks.target_mob[t] >= 0, params.tasks.target_mob[t], params.tasks.target_source_mob[t])


def valid_target_mobs(state: WorldState, params: EnvParams) -> chex.Array:
    """bool[N]: live mobs that are a target (sheared ones no longer count for shearing)."""
    kind = target_mob_kind(state, params)
    needs_wool = params.tasks.target_item[state.task_id] >= 0
    shearing_done = needs_wool & state.mobs.sheared
    return state.mobs.alive & (state.mobs.kind == kind) & (kind >= 0) & ~shearing_done


def exposed_target_cells(state: WorldState, params: EnvParams, block: chex.Array) -> tuple[chex.Array, chex.Array]:
    """Cells of ``block`` in the search window with a face open to air (not water): int32[K, 3], bool[K].

    One window one cell larger than the search on every side is sliced from the grid; the neighbour tests are
    static sub-slices of it (padding the whole grid instead would copy it every step)."""
    r = SEARCH_RADIUS
    lo_y, hi_y = SEARCH_HEIGHT
    shape = (2 * r + 1, hi_y - lo_y + 1, 2 * r + 1)
    outer = tuple(min(s + 2, full) for s, full in zip(shape, state.blocks.shape))
    size = jnp.array(state.blocks.shape)
    feet = jnp.floor(state.agent.pos).astype(jnp.int32)
    start = jnp.clip(feet - jnp.array([r + 1, 1 - lo_y, r + 1]), 0, size - jnp.array(outer))
    window = jax.lax.dynamic_slice(state.blocks, start, outer)
    inner = tuple(o - 2 for o in outer)

    def sub(offset):
        return jax.lax.slice(window, tuple(1 + d for d in offset), tuple(1 + d + n for d, n in zip(offset, inner)))

    def open_face(offset):
        n = sub(offset)
        return ~BLOCK_SOLID[n] & (n != BLOCK["water"])

    # a face open to air: above, or on a side (tree trunks are reached from the side)
    exposed = open_face((0, 1, 0)) | open_face((1, 0, 0)) | open_face((-1, 0, 0)) | open_face((0, 0, 1)) | \
        open_face((0, 0, -1))
    match = (sub((0, 0, 0)) == block) & exposed
    grid = jnp.stack(jnp.meshgrid(*[jnp.arange(n) for n in inner], indexing="ij"), -1).reshape(-1, 3)
    return grid + start + 1, match.reshape(-1)


def nearest_target(state: WorldState, params: EnvParams) -> TargetQuery:
    """The nearest target of the current instruction: a live target mob, or an exposed cell of the target block."""
    eye = state.agent.pos + jnp.array([0.0, EYE_HEIGHT, 0.0])
    mobs = state.mobs
    valid = valid_target_mobs(state, params)
    centres = mobs.pos + jnp.stack([jnp.zeros_like(mobs.pos[:, 0]), MOB_HEIGHT[mobs.kind] / 2,
                                    jnp.zeros_like(mobs.pos[:, 0])], -1)
    mob_d = jnp.where(valid, jnp.linalg.norm(centres - eye, axis=-1), jnp.inf)
    best_mob = jnp.argmin(mob_d)

    block = params.tasks.target_block[state.task_id]
    if params.has_block_targets:
        cells, match = exposed_target_cells(state, params, block)
        cell_centres = cells.astype(jnp.float32) + 0.5
        block_d = jnp.where(match & (block >= 0), jnp.linalg.norm(cell_centres - eye, axis=-1), jnp.inf)
    else:  # no instruction of this task set has a block target: skip the window search
        cells, cell_centres, block_d = jnp.full((1, 3), -1, jnp.int32), jnp.zeros((1, 3)), jnp.full((1,), jnp.inf)
    best_cell = jnp.argmin(block_d)

    use_mob = mob_d[best_mob] <= block_d[best_cell]
    distance = jnp.minimum(mob_d[best_mob], block_d[best_cell])
    point = jnp.where(use_mob, centres[best_mob], cell_centres[best_cell])
    cell = jnp.where(use_mob, jnp.full(3, -1, jnp.int32), cells[best_cell])
    visible = in_frustum(state, params, point) & clear_sight(state.blocks, eye, point, params.view_distance,
                                                             target_cell=cell)
    exists = jnp.isfinite(distance)
    return TargetQuery(
        point=point,
        distance=distance,
        mob=jnp.where(use_mob & exists, best_mob, -1).astype(jnp.int32),
        cell=jnp.where(~use_mob & exists, cell, -1),
        in_view=visible & exists,
    )


def in_frustum(state: WorldState, params: EnvParams, point: chex.Array) -> chex.Array:
    """True if ``point`` projects inside the image of the agent's camera."""
    agent = state.agent
    eye = agent.pos + jnp.array([0.0, EYE_HEIGHT, 0.0])
    f = forward_vector(agent.yaw, agent.pitch)
    r = right_vector(agent.yaw)
    u = jnp.cross(r, f)
    d = point - eye
    depth = jnp.dot(d, f)
    tan_v = jnp.tan(jnp.deg2rad(params.vertical_fov / 2))
    tan_h = tan_v * params.image_width / params.image_height
    x = jnp.dot(d, r) / jnp.maximum(depth, 1e-6)
    y = jnp.dot(d, u) / jnp.maximum(depth, 1e-6)
    return (depth > 0.05) & (jnp.abs(x) <= tan_h) & (jnp.abs(y) <= tan_v)
