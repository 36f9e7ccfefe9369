"""Rays through the world: camera vectors, voxel traversal along the crosshair, ray-box tests against mobs.

Interaction in Minecraft happens only along the centre ray (the crosshair); these functions find what it meets.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
from flax import struct

from copl_jax.world.blocks import BLOCK, BLOCK_OPAQUE, BLOCK_TARGETABLE
from copl_jax.world.mob_types import MOB_HEIGHT, MOB_WIDTH

EYE_HEIGHT = 1.62


def forward_vector(yaw: chex.Array, pitch: chex.Array) -> chex.Array:
    """Unit view direction float32[3] for yaw/pitch in degrees (Minecraft: yaw 0 -> +z, pitch + looks down)."""
    yaw_r, pitch_r = jnp.deg2rad(yaw), jnp.deg2rad(pitch)
    return jnp.stack(
        [-jnp.sin(yaw_r) * jnp.cos(pitch_r), -jnp.sin(pitch_r), jnp.cos(yaw_r) * jnp.cos(pitch_r)], axis=-1
    )


def right_vector(yaw: chex.Array) -> chex.Array:
    """Unit horizontal vector float32[3] to the viewer's right."""
    yaw_r = jnp.deg2rad(yaw)
    return jnp.stack([-jnp.cos(yaw_r), jnp.zeros_like(yaw_r), -jnp.sin(yaw_r)], axis=-1)


def heading_vector(heading: chex.Array) -> chex.Array:
    """Horizontal unit direction float32[..., 2] (x, z) of a heading in degrees."""
    h = jnp.deg2rad(heading)
    return jnp.stack([-jnp.sin(h), jnp.cos(h)], axis=-1)


def yaw_towards(dx: chex.Array, dz: chex.Array) -> chex.Array:
    """The yaw (degrees) that looks along the horizontal offset (dx, dz)."""
    return jnp.rad2deg(jnp.arctan2(-dx, dz))


def block_at(blocks: chex.Array, cell: chex.Array, outside: int = BLOCK["air"]) -> chex.Array:
    """Block id at integer cell(s) int32[..., 3]; ``outside`` beyond the world."""
    shape = jnp.array(blocks.shape)
    inside = jnp.all((cell >= 0) & (cell < shape), axis=-1)
    c = jnp.clip(cell, 0, shape - 1)
    return jnp.where(inside, blocks[c[..., 0], c[..., 1], c[..., 2]], outside)


@struct.dataclass
class VoxelHits:
    """First cells met along a ray: the first the attack ray stops at and the first water cell."""

    block_t: chex.Array  # float32[], distance to the first targetable cell (inf if none within range)
    block_cell: chex.Array  # int32[3]
    water_t: chex.Array  # float32[]
    water_cell: chex.Array  # int32[3]
    opaque_t: chex.Array  # float32[], distance to the first opaque cell (line of sight)


def traverse_voxels(blocks: chex.Array, origin: chex.Array, direction: chex.Array, max_dist: float,
                    num_steps: int) -> VoxelHits:
    """Amanatides-Woo traversal for ``num_steps`` cells from ``origin`` along unit ``direction``."""
    cell = jnp.floor(origin).astype(jnp.int32)
    step = jnp.where(direction >= 0, 1, -1).astype(jnp.int32)
    safe = jnp.where(jnp.abs(direction) < 1e-9, 1e-9, direction)
    t_delta = jnp.abs(1.0 / safe)
    next_boundary = cell + (step > 0)
    t_max = (next_boundary - origin) / safe
    inf = jnp.float32(jnp.inf)
    init = (cell, t_max, jnp.float32(0.0), inf, jnp.full(3, -1, jnp.int32), inf, jnp.full(3, -1, jnp.int32), inf)

    def visit(carry, _):
        cell, t_max, t_enter, block_t, block_cell, water_t, water_cell, opaque_t = carry
        block = block_at(blocks, cell)
        in_range = t_enter <= max_dist
        hit_target = in_range & BLOCK_TARGETABLE[block] & jnp.isinf(block_t)
        block_t = jnp.where(hit_target, t_enter, block_t)
        block_cell = jnp.where(hit_target, cell, block_cell)
        hit_water = in_range & (block == BLOCK["water"]) & jnp.isinf(water_t)
        water_t = jnp.where(hit_water, t_enter, water_t)
        water_cell = jnp.where(hit_water, cell, water_cell)
        hit_opaque = in_range & BLOCK_OPAQUE[block] & jnp.isinf(opaque_t)
        opaque_t = jnp.where(hit_opaque, t_enter, opaque_t)
        axis = jnp.argmin(t_max)
        one_hot = jnp.arange(3) == axis
        t_enter = t_max[axis]
        cell = cell + jnp.where(one_hot, step, 0)
        t_max = t_max + jnp.where(one_hot, t_delta, 0.0)
        return (cell, t_max, t_enter, block_t, block_cell, water_t, water_cell, opaque_t), None

    out, _ = jax.lax.scan(visit, init, None, length=num_steps)
    _, _, _, block_t, block_cell, water_t, water_cell, opaque_t = out
    return VoxelHits(block_t, block_cell, water_t, water_cell, opaque_t)


def ray_box_distance(origin: chex.Array, direction: chex.Array, box_min: chex.Array, box_max: chex.Array) -> chex.Array:
    """Slab test: distance along the ray to axis-aligned boxes float32[..., 3]; inf where missed or behind."""
    safe = jnp.where(jnp.abs(direction) < 1e-9, 1e-9, direction)
    t1 = (box_min - origin) / safe
    t2 = (box_max - origin) / safe
    t_near = jnp.max(jnp.minimum(t1, t2), axis=-1)
    t_far = jnp.min(jnp.maximum(t1, t2), axis=-1)
    hit = (t_far >= jnp.maximum(t_near, 0.0))
    return jnp.where(hit, jnp.maximum(t_near, 0.0), jnp.inf)


def mob_boxes(kind: chex.Array, pos: chex.Array) -> tuple[chex.Array, chex.Array]:
    """Hit boxes (min, max) float32[N, 3] of mobs (axis-aligned, as Minecraft's)."""
    half = MOB_WIDTH[kind] / 2
    height = MOB_HEIGHT[kind]
    lo = pos - jnp.stack([half, jnp.zeros_like(half), half], axis=-1)
    hi = pos + jnp.stack([half, height, half], axis=-1)
    return lo, hi


def mob_ray_distances(origin: chex.Array, direction: chex.Array, kind: chex.Array, pos: chex.Array,
                      alive: chex.Array) -> chex.Array:
    """Distance float32[N] from the ray origin to each live mob's hit box (inf if missed or dead)."""
    lo, hi = mob_boxes(kind, pos)
    t = ray_box_distance(origin[None], direction[None], lo, hi)
    return jnp.where(alive, t, jnp.inf)


@struct.dataclass
class CrosshairTarget:
    """What the centre ray points at within reach."""

    mob: chex.Array  # int32[], mob slot, -1 if the ray meets no mob first within reach
    block_cell: chex.Array  # int32[3], first targetable block within block reach (-1s if none or a mob is nearer)
    block: chex.Array  # int32[], its id (air if none)
    water: chex.Array  # bool[], the ray meets water (before any targetable block) within block reach
    mob_t: chex.Array  # float32[]
    block_t: chex.Array  # float32[]


def crosshair_target(blocks: chex.Array, eye: chex.Array, direction: chex.Array, mob_kind: chex.Array,
                     mob_pos: chex.Array, mob_alive: chex.Array, reach_mob: float,
                     reach_block: float) -> CrosshairTarget:
    """Resolve the centre ray: the nearest of a mob within ``reach_mob`` and a block within ``reach_block``."""
    hits = traverse_voxels(blocks, eye, direction, reach_block, num_steps=int(reach_block * 1.8) + 3)
    t_mobs = mob_ray_distances(eye, direction, mob_kind, mob_pos, mob_alive)
    nearest = jnp.argmin(t_mobs)
    mob_t = t_mobs[nearest]
    mob_ok = (mob_t <= reach_mob) & (mob_t < hits.block_t) & (mob_t < hits.opaque_t)
    block_ok = (hits.block_t <= reach_block) & ~mob_ok
    water_ok = (hits.water_t <= reach_block) & (hits.water_t < hits.block_t) & ~mob_ok
    return CrosshairTarget(
        mob=jnp.where(mob_ok, nearest, -1).astype(jnp.int32),
        block_cell=jnp.where(block_ok, hits.block_cell, -1),
        block=jnp.where(block_ok, block_at(blocks, hits.block_cell), BLOCK["air"]).astype(jnp.int32),
        water=water_ok,
        mob_t=jnp.where(mob_ok, mob_t, jnp.inf),
        block_t=jnp.where(block_ok, hits.block_t, jnp.inf),
    )


def clear_sight(blocks: chex.Array, eye: chex.Array, point: chex.Array, max_dist: float,
                target_cell: chex.Array | None = None, samples_per_block: int = 3) -> chex.Array:
    """True if no opaque cell lies between ``eye`` and ``point`` (the target's own cell excepted).

    Samples the segment at fixed spacing in one gather instead of an exact traversal: a corner clipped by less than
    a third of a block can be missed, which is fine for bookkeeping ("is the target in sight") and far cheaper
    than a sequential scan."""
    delta = point - eye
    dist = jnp.linalg.norm(delta)
    n = int(max_dist * samples_per_block)
    t = (jnp.arange(n, dtype=jnp.float32) + 0.5) / n  # fractions of the way from the eye to the point
    pts = eye[None] + t[:, None] * delta[None]
    cells = jnp.floor(pts).astype(jnp.int32)
    own = jnp.full(3, -7, jnp.int32) if target_cell is None else target_cell
    before = (t * dist < dist - 1e-3) & ~jnp.all(cells == own, axis=-1)
    blocked = jnp.any(BLOCK_OPAQUE[block_at(blocks, cells)] & before)
    return ~blocked & (dist <= max_dist)


__all__ = [
    "EYE_HEIGHT",
    "CrosshairTarget",
    "VoxelHits",
    "block_at",
    "crosshair_target",
    "forward_vector",
    "heading_vector",
    "clear_sight",
    "mob_boxes",
    "mob_ray_distances",
    "ray_box_distance",
    "right_vector",
    "traverse_voxels",
    "yaw_towards",
]
