"""Seeded terrain: each biome has what its tasks need, starts are on free land, the same seed gives the same world."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from copl_jax.world.blocks import BIOME, BLOCK
from copl_jax.world.terrain import SPAWN_MARGIN, biome_pools, generate_pool, generate_pools

SHAPE = (40, 24, 40)


@pytest.fixture(scope="module", params=list(BIOME))
def pool(request):
    biome = request.param
    return biome, jax.tree.map(np.asarray, generate_pool(jax.random.PRNGKey(3), BIOME[biome], SHAPE, 3))


def counts(blocks):
    return np.bincount(blocks.ravel(), minlength=len(BLOCK))


def test_biome_content(pool):
    biome, t = pool
    c = counts(t.blocks) / t.blocks.shape[0]
    columns = SHAPE[0] * SHAPE[2]
    assert c[BLOCK["bedrock"]] == columns  # one full bedrock floor per world
    if biome == "river":
        assert c[BLOCK["water"]] > 2 * 4 * SHAPE[2] * 0.8  # a 2-deep channel at least 4 wide along the world
        assert c[BLOCK["sand"]] > 0 and c[BLOCK["dirt"]] > 0
    else:
        assert c[BLOCK["water"]] == 0
    if biome == "forest":
        assert c[BLOCK["log"]] > 60 and c[BLOCK["leaves"]] > 600 and c[BLOCK["red_mushroom"]] > 0
    if biome == "flower_forest":
        assert c[BLOCK["red_flower"]] > 0.02 * columns and c[BLOCK["log"]] > 30
    if biome == "plains":
        assert c[BLOCK["tall_grass"]] > 0.05 * columns and c[BLOCK["log"]] < c[BLOCK["tall_grass"]]


def test_start_columns_are_free_land_near_the_centre(pool):
    _, t = pool
    for w in range(t.blocks.shape[0]):
        for x, z in t.spawn_columns[w]:
            g = t.ground_height[w, x, z]
            assert SPAWN_MARGIN <= x < SHAPE[0] - SPAWN_MARGIN and SPAWN_MARGIN <= z < SHAPE[2] - SPAWN_MARGIN
            below, feet, head = t.blocks[w, x, g - 1, z], t.blocks[w, x, g, z], t.blocks[w, x, g + 1, z]
            assert below in (BLOCK["grass"], BLOCK["dirt"], BLOCK["sand"])
            assert feet not in (BLOCK["log"], BLOCK["leaves"], BLOCK["water"])
            assert head not in (BLOCK["log"], BLOCK["leaves"], BLOCK["water"])


def test_same_seed_same_world_other_seed_other_world():
    a = generate_pool(jax.random.PRNGKey(5), BIOME["plains"], SHAPE, 2)
    b = generate_pool(jax.random.PRNGKey(5), BIOME["plains"], SHAPE, 2)
    c = generate_pool(jax.random.PRNGKey(6), BIOME["plains"], SHAPE, 2)
    assert np.array_equal(a.blocks, b.blocks)
    assert not np.array_equal(a.blocks, c.blocks)
    assert not np.array_equal(a.blocks[0], a.blocks[1])  # worlds of one pool differ


def test_all_biomes_in_one_call_give_each_biomes_own_pool(pool):
    """generate_pools reads each biome's style from a traced id: the same worlds as one call per biome."""
    biome, one = pool
    others = [b for b in BIOME if b != biome][:1]
    keys = [jax.random.PRNGKey(3), jax.random.PRNGKey(3)]
    both = generate_pools(keys, [BIOME[biome], BIOME[others[0]]], SHAPE, 3)
    for field in one._fields:
        np.testing.assert_array_equal(np.asarray(getattr(both[0], field)), getattr(one, field))
    assert not np.array_equal(np.asarray(both[1].blocks), one.blocks)  # another biome's style, same key


def test_seeded_pools_are_the_pools_of_the_folded_keys():
    """biome_pools (make's) derives biome b's key as fold_in(PRNGKey(seed), b) inside its program: the same worlds
    as generate_pools given those keys, stacked [biomes, pool, ...]."""
    biomes = [BIOME["plains"], BIOME["river"]]
    stacked = biome_pools(11, biomes, SHAPE, 2)
    pools = generate_pools([jax.random.fold_in(jax.random.PRNGKey(11), b) for b in biomes], biomes, SHAPE, 2)
    for field in stacked._fields:
        got = np.asarray(getattr(stacked, field))
        assert got.shape[:2] == (2, 2), field
        for i, p in enumerate(pools):
            np.testing.assert_array_equal(got[i], np.asarray(getattr(p, field)), err_msg=field)
