"""Seeded terrain: value-noise height fields, trees, plants and rivers for each biome, in jitted JAX.

``generate_terrain(key, biome, shape)`` builds one world. ``make`` generates a pool of such worlds per biome once,
and ``reset`` draws from the pool (see docs/design.md: generating 100k voxels on every auto-reset would cost more
than the whole step). The biome is a traced id (its style is read from ``STYLE_TABLE``), so one compiled program
serves every biome: ``generate_pools`` (explicit keys) and ``biome_pools`` (make's: keys from the world seed) build
the pools of all of a task set's biomes in one call, so ``make`` compiles once, not once per biome.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from copl_jax.world.blocks import BIOME, BLOCK


class BiomeStyle(NamedTuple):
    relief: float  # amplitude of the height field, blocks
    tree_prob: float  # chance that a 6 x 6 cell holds a tree
    tall_grass: float  # per grass column
    red_flower: float
    other_flowers: float  # split evenly between yellow, blue and white
    mushroom: float
    river: bool


BIOME_STYLE = {
    BIOME["plains"]: BiomeStyle(1.5, 0.10, 0.10, 0.006, 0.012, 0.0, False),
    BIOME["forest"]: BiomeStyle(2.0, 0.65, 0.06, 0.002, 0.004, 0.012, False),
    BIOME["flower_forest"]: BiomeStyle(1.5, 0.40, 0.04, 0.05, 0.12, 0.0, False),
    BIOME["river"]: BiomeStyle(1.0, 0.08, 0.08, 0.004, 0.008, 0.0, True),
}
# The styles as arrays indexed by biome id. Plant thresholds are cumulative sums made here in float64, then
# rounded once to float32, as the comparisons with Python floats did before the biome was traced.
_STYLES = [style for _, style in sorted(BIOME_STYLE.items())]  # in biome-id order
_PLANT_EDGES = np.array([[s.tall_grass, s.tall_grass + s.red_flower,
                          s.tall_grass + s.red_flower + s.other_flowers / 3,
                          s.tall_grass + s.red_flower + 2 * (s.other_flowers / 3),
                          s.tall_grass + s.red_flower + s.other_flowers,
                          s.tall_grass + s.red_flower + s.other_flowers + s.mushroom] for s in _STYLES])
STYLE_TABLE = {
    "relief": jax.device_put(np.array([s.relief for s in _STYLES], np.float32)),
    "tree_prob": jax.device_put(np.array([s.tree_prob for s in _STYLES], np.float32)),
    "plant_edges": jax.device_put(_PLANT_EDGES.astype(np.float32)),  # [biomes, 6]
    "river": jax.device_put(np.array([s.river for s in _STYLES], bool)),
}
TREE_CELL = 6  # trees sit on a jittered grid of this pitch so canopies never overlap
RIVER_HALF_WIDTH = 2.5
SAND_BANK = 1.5  # sand beyond the water's edge
DIRT_BANK = 4.5  # exposed dirt patches up to this far from the river's centre line
SPAWN_MARGIN = 16  # agent starts this far from the world's edge, so every spawn range fits


class Terrain(NamedTuple):
    blocks: jax.Array  # uint8[X, Y, Z]
    ground_height: jax.Array  # int32[X, Z]
    spawnable: jax.Array  # bool[X, Z]
    spawn_columns: jax.Array  # int32[C, 2]


def value_noise(key: jax.Array, shape: tuple[int, int], cell: int) -> jax.Array:
    """Smooth noise in [-1, 1] on an ``shape`` grid: random lattice values every ``cell`` columns, smoothstep-blended."""
    gx, gz = shape[0] // cell + 2, shape[1] // cell + 2
    lattice = jax.random.uniform(key, (gx, gz), minval=-1.0, maxval=1.0)
    x = jnp.arange(shape[0]) / cell
    z = jnp.arange(shape[1]) / cell
    x0, z0 = jnp.floor(x).astype(jnp.int32), jnp.floor(z).astype(jnp.int32)
    fx, fz = x - x0, z - z0
    sx, sz = fx * fx * (3 - 2 * fx), fz * fz * (3 - 2 * fz)
    a = lattice[x0[:, None], z0[None, :]]
    b = lattice[x0[:, None] + 1, z0[None, :]]
    c = lattice[x0[:, None], z0[None, :] + 1]
    d = lattice[x0[:, None] + 1, z0[None, :] + 1]
    top = a + (b - a) * sx[:, None]
    bottom = c + (d - c) * sx[:, None]
    return top + (bottom - top) * sz[None, :]


@partial(jax.jit, static_argnames=("shape", "num_spawn_columns"))
def generate_terrain(key: jax.Array, biome: jax.Array | int, shape: tuple[int, int, int],
                     num_spawn_columns: int = 64) -> Terrain:
    """One world of ``biome`` (an id of ``BIOME``, traced or not) with ``shape = (X, Y, Z)``."""
    relief, tree_prob = STYLE_TABLE["relief"][biome], STYLE_TABLE["tree_prob"][biome]
    edges, river = STYLE_TABLE["plant_edges"][biome], STYLE_TABLE["river"][biome]
    size_x, size_y, size_z = shape
    keys = jax.random.split(key, 8)
    base = size_y // 3  # ground level: room below for stone, above for trees
    height = (
        0.7 * value_noise(keys[0], (size_x, size_z), 16) + 0.3 * value_noise(keys[1], (size_x, size_z), 6)
    ) * relief

    xs = jnp.arange(size_x, dtype=jnp.float32)[:, None] + 0.5
    zs = jnp.arange(size_z, dtype=jnp.float32)[None, :] + 0.5
    phase = jax.random.uniform(keys[2], (), minval=0.0, maxval=2 * jnp.pi)
    centre_x = size_x / 2 + 6.0 * jnp.sin(zs * (2 * jnp.pi / (0.9 * size_z)) + phase)
    river_dist = jnp.where(river, jnp.abs(xs - centre_x), jnp.inf)
    # the land slopes down to the river so banks meet the water level
    height = jnp.where(river, height * jnp.clip((river_dist - DIRT_BANK) / 6.0, 0.0, 1.0), height)
    ground = (base + jnp.round(height)).astype(jnp.int32)  # first free cell above the ground
    channel = river_dist < RIVER_HALF_WIDTH
    sand_bank = (river_dist >= RIVER_HALF_WIDTH) & (river_dist < RIVER_HALF_WIDTH + SAND_BANK)
    dirt_patch = (
        (river_dist >= RIVER_HALF_WIDTH + SAND_BANK)
        & (river_dist < DIRT_BANK)
        & (value_noise(keys[3], (size_x, size_z), 3) > -0.2)
    )

    y = jnp.arange(size_y)[None, :, None]
    g = ground[:, None, :]
    blocks = jnp.where(y < g - 3, BLOCK["stone"], BLOCK["air"])
    blocks = jnp.where((y >= g - 3) & (y < g - 1), BLOCK["dirt"], blocks)
    top = jnp.where(sand_bank, BLOCK["sand"], jnp.where(dirt_patch, BLOCK["dirt"], BLOCK["grass"]))
    blocks = jnp.where(y == g - 1, top[:, None, :], blocks)
    # river: a 2-deep water channel over a sand bed, level with the banks
    ch = channel[:, None, :]
    blocks = jnp.where(ch & (y == g - 3), BLOCK["sand"], blocks)
    blocks = jnp.where(ch & (y >= g - 2) & (y < g), BLOCK["water"], blocks)
    sand_below = (sand_bank[:, None, :]) & (y >= g - 3) & (y < g - 1)
    blocks = jnp.where(sand_below, BLOCK["sand"], blocks)
    blocks = jnp.where(y == 0, BLOCK["bedrock"], blocks)

    # trees: one candidate per TREE_CELL x TREE_CELL cell, trunk 4-6 high, canopy of radius 2 then 1
    cells_x, cells_z = size_x // TREE_CELL + 1, size_z // TREE_CELL + 1
    has_tree = jax.random.uniform(keys[4], (cells_x, cells_z)) < tree_prob
    offset = jax.random.randint(keys[5], (2, cells_x, cells_z), 2, TREE_CELL - 2)
    trunk_h = jax.random.randint(keys[6], (cells_x, cells_z), 4, 7)
    ix = jnp.arange(size_x)[:, None]
    iz = jnp.arange(size_z)[None, :]
    cx, cz = ix // TREE_CELL, iz // TREE_CELL
    tx = cx * TREE_CELL + offset[0][cx, cz]
    tz = cz * TREE_CELL + offset[1][cx, cz]
    txc, tzc = jnp.clip(tx, 0, size_x - 1), jnp.clip(tz, 0, size_z - 1)
    tree_ok = has_tree[cx, cz] & (tx < size_x) & (tz < size_z)
    tree_ok = tree_ok & (river_dist[txc, tzc] > DIRT_BANK + 1.0) & (top[txc, tzc] == BLOCK["grass"])
    tree_ground = ground[txc, tzc]
    top_y = tree_ground + trunk_h[cx, cz] - 1  # highest log
    dx, dz = jnp.abs(ix - tx), jnp.abs(iz - tz)
    is_trunk_col = tree_ok & (dx == 0) & (dz == 0)
    yy = y  # [1, Y, 1]
    rel = yy - top_y[:, None, :]  # height relative to the top log
    cheb = jnp.maximum(dx, dz)[:, None, :]
    corner = ((dx == 2) & (dz == 2))[:, None, :]
    canopy = ((rel >= -1) & (rel <= 0) & (cheb <= 2) & ~corner) | ((rel == 1) & (cheb <= 1))
    canopy = canopy | ((rel == 2) & ((dx + dz)[:, None, :] <= 1))
    canopy = canopy & tree_ok[:, None, :]
    trunk = is_trunk_col[:, None, :] & (yy >= tree_ground[:, None, :]) & (rel <= 0)
    blocks = jnp.where(canopy & (blocks == BLOCK["air"]), BLOCK["leaves"], blocks)
    blocks = jnp.where(trunk, BLOCK["log"], blocks)

    # plants on free grass columns
    u = jax.random.uniform(keys[7], (size_x, size_z))
    plant = jnp.where(u < edges[0], BLOCK["tall_grass"], BLOCK["air"])
    for lo, hi, kind in ((0, 1, "red_flower"), (1, 2, "yellow_flower"), (2, 3, "blue_flower"), (3, 4, "white_flower"),
                         (4, 5, "red_mushroom")):
        plant = jnp.where((u >= edges[lo]) & (u < edges[hi]), BLOCK[kind], plant)
    free_grass = (top == BLOCK["grass"]) & ~channel
    feet_cell = jnp.take_along_axis(blocks, ground[:, None, :], axis=1)[:, 0, :]
    plant = jnp.where(free_grass & (feet_cell == BLOCK["air"]), plant, BLOCK["air"])
    blocks = jnp.where((y == g) & (plant[:, None, :] != BLOCK["air"]), plant[:, None, :], blocks)
    blocks = blocks.astype(jnp.uint8)

    # where things may start: dry land whose feet and head cells are free of logs and leaves
    feet = jnp.take_along_axis(blocks, ground[:, None, :], axis=1)[:, 0, :]
    head = jnp.take_along_axis(blocks, jnp.minimum(ground + 1, size_y - 1)[:, None, :], axis=1)[:, 0, :]
    free = lambda b: (b != BLOCK["log"]) & (b != BLOCK["leaves"]) & (b != BLOCK["water"])  # noqa: E731
    spawnable = ~channel & free(feet) & free(head) & (ground + 2 < size_y)
    central = (
        (ix >= SPAWN_MARGIN) & (ix < size_x - SPAWN_MARGIN) & (iz >= SPAWN_MARGIN) & (iz < size_z - SPAWN_MARGIN)
    )
    agent_ok = spawnable & central
    # by a river, start close enough to see and reach the water and the banks
    near_bank = (river_dist > RIVER_HALF_WIDTH + 1.0) & (river_dist < RIVER_HALF_WIDTH + 5.0)
    agent_ok = agent_ok & (near_bank | ~river)
    weights = agent_ok.reshape(-1).astype(jnp.float32)
    flat = jax.random.choice(
        jax.random.fold_in(key, 99), size_x * size_z, (num_spawn_columns,), p=weights / jnp.maximum(weights.sum(), 1.0)
    )
    spawn_columns = jnp.stack([flat // size_z, flat % size_z], axis=-1).astype(jnp.int32)
    return Terrain(blocks, ground, spawnable, spawn_columns)


def generate_pool(key: jax.Array, biome: int, shape: tuple[int, int, int], pool_size: int) -> Terrain:
    """``pool_size`` worlds of one biome, stacked along a leading axis."""
    return generate_pools([key], [biome], shape, pool_size)[0]


def generate_pools(keys: Sequence[jax.Array], biomes: Sequence[int], shape: tuple[int, int, int], pool_size: int
                   ) -> list[Terrain]:
    """One pool of ``pool_size`` worlds per (key, biome), from one compiled program for any number of biomes."""
    stacked = _pools(jnp.stack(list(keys)), jnp.asarray(list(biomes), jnp.int32), shape, pool_size)
    return [jax.tree.map(lambda a: a[i], stacked) for i in range(len(biomes))]


def biome_pools(seed: int, biomes: Sequence[int], shape: tuple[int, int, int], pool_size: int) -> Terrain:
    """The pools of ``make`` for world seed ``seed``: biome b's pool comes from ``fold_in(PRNGKey(seed), b)``.
    Stacked: every leaf is [len(biomes), pool_size, ...]. One program: the keys are made inside it too, since each
    eager op on the way (seeding, folding, stacking, then slicing per biome) compiled a program of its own."""
    return _seeded_pools(np.int32(seed), np.asarray(biomes, np.int32), shape, pool_size)


# Run once per process: at XLA's default backend optimisation the compile costs several times the work it saves;
# level 0 makes the same worlds (docs/world.md has the figures).
_ONCE = {"xla_backend_optimization_level": 0}


def _pool_stack(keys: jax.Array, biomes: jax.Array, shape: tuple[int, int, int], pool_size: int) -> Terrain:
    def pool(key, biome):
        return jax.vmap(lambda k: generate_terrain(k, biome, shape))(jax.random.split(key, pool_size))

    return jax.lax.map(lambda kb: pool(*kb), (keys, biomes))


_pools = partial(jax.jit, static_argnames=("shape", "pool_size"), compiler_options=_ONCE)(_pool_stack)


@partial(jax.jit, static_argnames=("shape", "pool_size"), compiler_options=_ONCE)
def _seeded_pools(seed: jax.Array, biomes: jax.Array, shape: tuple[int, int, int], pool_size: int) -> Terrain:
    keys = jax.vmap(lambda b: jax.random.fold_in(jax.random.PRNGKey(seed), b))(biomes)
    return _pool_stack(keys, biomes, shape, pool_size)
