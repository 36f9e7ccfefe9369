"""The first-person renderer: camera geometry, occlusion, class coverage, batching, and agreement with a brute-force
NumPy ray caster (tests/render_reference.py).

Frames are 20 x 32 and every world but the tall one is 32 x 24 x 32, so the file compiles three programs (a frame,
a batch of three frames, a tall world's frame) and each test is then a handful of milliseconds.
"""

from __future__ import annotations

import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from copl_jax.world import render as R
from copl_jax.world.blocks import BIOME, BLOCK, BLOCK_NAMES
from copl_jax.world.classes import CLASS, CLASS_NAMES, NUM_CLASSES, SKY_CLASS
from copl_jax.world.mob_types import MOB_NAMES
from copl_jax.world.terrain import generate_terrain
from render_reference import reference_render
from scenes import flat_world, make_params, make_state

H, W = 20, 32
PARAMS = make_params(H, W)
GROUND = 4  # flat worlds: the grass top is at y = 4, so the agent stands at y = 4 with its eyes at 5.62
SHAPE = (32, 24, 32)


@functools.cache
def _render():
    return jax.jit(R.render)


@functools.cache
def _render_batch():
    return jax.jit(jax.vmap(R.render, in_axes=(0, None)))


def frame(state, params=PARAMS):
    rgb, seg = _render()(state, params)
    return np.asarray(rgb), np.asarray(seg)


def frames(states):
    """Three states rendered as one vmapped batch (every batch here has three, so one program serves them)."""
    assert len(states) == 3, len(states)
    rgb, seg = _render_batch()(jax.tree.map(lambda *xs: jnp.stack(xs), *states), PARAMS)
    chex.assert_shape(rgb, (3, H, W, 3))
    chex.assert_shape(seg, (3, H, W))
    assert rgb.dtype == jnp.uint8 and seg.dtype == jnp.int32
    return np.asarray(rgb), np.asarray(seg)


def centroid(mask: np.ndarray) -> tuple[float, float]:
    rows, cols = np.nonzero(mask)
    assert rows.size, "the object is not in the frame"
    return rows.mean(), cols.mean()


def block_ahead(yaw=0.0, pitch=0.0, block="stone", distance=4.5):
    """A single block at eye height ``distance`` blocks in front of an agent at (16.5, 4, 16.5) looking along +z."""
    blocks = flat_world(SHAPE, GROUND)
    z = int(16.5 + distance)
    blocks[16, GROUND + 1, z] = BLOCK[block]  # cell y = 5 holds the eyes' height 5.62
    return make_state(blocks, (16.5, GROUND, 16.5), yaw=yaw, pitch=pitch), np.array([16.5, GROUND + 1.5, z + 0.5])


def projected(state, point):
    cam = R.camera(state.agent.pos + jnp.array([0.0, R.EYE_HEIGHT, 0.0]), state.agent.yaw, state.agent.pitch, H, W,
                   PARAMS.vertical_fov)
    row, col, depth = R.project_points(cam, jnp.asarray(point, jnp.float32))
    return float(row), float(col), float(depth)


# ------------------------------------------------------------------------------------------------- camera
def test_block_straight_ahead_is_at_the_image_centre():
    state, centre = block_ahead()
    _, seg = frame(state)
    stone = seg == CLASS["stone"]
    chex.assert_trees_all_equal(stone[H // 2 - 1 : H // 2 + 1, W // 2 - 1 : W // 2 + 1], np.ones((2, 2), bool))
    _, col = centroid(stone)
    assert abs(col - (W - 1) / 2) < 0.5  # left-right symmetric about the centre
    row, col, depth = projected(state, centre)
    assert abs(col - (W - 1) / 2) < 1e-3 and depth > 0
    assert abs(centroid(stone)[0] - row) < 1.0


@pytest.mark.parametrize("yaw, pitch, d_row, d_col", [(20.0, 0.0, 0, -1), (-20.0, 0.0, 0, 1), (0.0, 20.0, -1, 0),
                                                      (0.0, -20.0, 1, 0)])
def test_turning_moves_the_image_the_right_way(yaw, pitch, d_row, d_col):
    """Turning right (yaw +) moves a fixed block left in the image; looking down (pitch +) moves it up."""
    state0, centre = block_ahead()
    state1, _ = block_ahead(yaw=yaw, pitch=pitch)
    r0, c0 = centroid(frame(state0)[1] == CLASS["stone"])
    r1, c1 = centroid(frame(state1)[1] == CLASS["stone"])
    focal = (H / 2) / np.tan(np.radians(PARAMS.vertical_fov / 2))  # pixels per unit of tan(angle)
    expected = focal * np.tan(np.radians(20.0))  # ~5 pixels
    assert (r1 - r0) * d_row > 0.6 * expected or d_row == 0
    assert (c1 - c0) * d_col > 0.6 * expected or d_col == 0
    assert abs(r1 - r0) < 1.0 or d_row != 0
    assert abs(c1 - c0) < 1.0 or d_col != 0
    row, col, _ = projected(state1, centre)  # and project_points agrees with the picture
    assert abs(r1 - row) < 1.0 and abs(c1 - col) < 1.0


def test_sky_ground_and_horizon():
    """Looking level over a flat world: sky above the horizon, grass below, the horizon in the middle rows."""
    state = make_state(flat_world(SHAPE, GROUND), (16.5, GROUND, 16.5))
    rgb, seg = frame(state)
    assert (seg[0] == SKY_CLASS).all() and (seg[-1] == CLASS["grass"]).all()
    horizon = np.argmax(seg[:, W // 2] != SKY_CLASS)
    assert H // 2 - 1 <= horizon <= H // 2 + 1
    sky, grass = rgb[0].astype(int), rgb[-1].astype(int)
    assert (sky[:, 2] > sky[:, 0]).all() and (grass[:, 1] > grass[:, 0]).all()  # blue sky, green grass


# ---------------------------------------------------------------------------------------------- occlusion
def test_mob_in_front_of_a_wall_hides_it():
    blocks = flat_world(SHAPE, GROUND)
    blocks[8:25, GROUND : GROUND + 4, 23] = BLOCK["stone"]  # a wall 6.5 blocks ahead
    cow = [("cow", (16.5, GROUND, 19.5), 90.0)]  # side on, 3 blocks ahead; looking down a little at its body
    _, seg = frame(make_state(blocks, (16.5, GROUND, 16.5), pitch=12.0, mobs=cow))
    _, bare = frame(make_state(blocks, (16.5, GROUND, 16.5), pitch=12.0))
    cow_pixels = seg == CLASS["cow"]
    assert seg[H // 2, W // 2] == CLASS["cow"] and cow_pixels.sum() >= 20
    assert (bare[cow_pixels] == CLASS["stone"]).sum() >= 5  # the cow hides part of the wall...
    np.testing.assert_array_equal(seg[~cow_pixels], bare[~cow_pixels])  # ...and nothing else changes


def test_wall_in_front_of_a_mob_hides_it():
    blocks = flat_world(SHAPE, GROUND)
    blocks[13:21, GROUND : GROUND + 3, 18] = BLOCK["log"]  # a wall 1.5 blocks ahead, wider than the cow
    cow = [("cow", (16.5, GROUND, 20.5), 90.0)]
    _, seen = frame(make_state(flat_world(SHAPE, GROUND), (16.5, GROUND, 16.5), pitch=10.0, mobs=cow))
    _, hidden = frame(make_state(blocks, (16.5, GROUND, 16.5), pitch=10.0, mobs=cow))
    assert (seen == CLASS["cow"]).sum() >= 8
    assert not (hidden == CLASS["cow"]).any() and hidden[H // 2, W // 2] == CLASS["log"]


def test_mobs_occlude_each_other_by_distance():
    near, far = ("pig", (16.5, GROUND, 19.0), 90.0), ("cow", (16.5, GROUND, 22.0), 90.0)
    _, seg = frame(make_state(flat_world(SHAPE, GROUND), (16.5, GROUND, 16.5), pitch=10.0, mobs=[far, near]))
    assert (seg == CLASS["pig"]).any() and (seg == CLASS["cow"]).any()
    r_pig, _ = centroid(seg == CLASS["pig"])
    assert r_pig > centroid(seg == CLASS["cow"])[0]  # the nearer pig stands lower in the image
    pig_cols = np.nonzero((seg == CLASS["pig"]).any(axis=0))[0]
    assert not (seg[H // 2 + 3 :, pig_cols] == CLASS["cow"]).any()  # no cow legs drawn over the pig


def test_dead_mobs_are_not_drawn_and_sheared_sheep_are_thinner():
    def pixels(*spec):
        _, seg = frame(make_state(flat_world(SHAPE, GROUND), (16.5, GROUND, 16.5), mobs=[spec]))
        return seg == CLASS["sheep"]

    woolly = pixels("sheep", (16.5, GROUND, 19.5), 90.0)
    sheared = pixels("sheep", (16.5, GROUND, 19.5), 90.0, True)
    dead = pixels("sheep", (16.5, GROUND, 19.5), 90.0, False, False)
    assert woolly.sum() > sheared.sum() > 0 and not dead.any()


# ------------------------------------------------------------------------------------------------ classes
def test_every_class_is_reachable():
    """Blocks as pillars and plants on grass in one view, the animals and a drop in two more, and the sky."""
    blocks = flat_world(SHAPE, GROUND)
    solid = ["grass", "dirt", "sand", "stone", "water", "log", "leaves", "bedrock"]
    for i, name in enumerate(solid):
        blocks[12 + i, GROUND : GROUND + 2, 21] = BLOCK[name]
    plants = ["red_flower", "yellow_flower", "blue_flower", "white_flower", "tall_grass", "red_mushroom"]
    for i, name in enumerate(plants):
        blocks[13 + i, GROUND, 19] = BLOCK[name]
    seen = set(np.unique(frame(make_state(blocks, (16.0, GROUND, 16.5), pitch=15.0))[1]))
    for group in (MOB_NAMES[:4], MOB_NAMES[4:]):
        mobs = [(name, (19.0 - 2.0 * i, GROUND, 23.0), 90.0) for i, name in enumerate(group)]
        state = make_state(flat_world(SHAPE, GROUND), (16.0, GROUND, 16.5), pitch=10.0, mobs=mobs,
                           drops=[("wool", (16.0, GROUND + 0.2, 18.5))])
        seen |= set(np.unique(frame(state)[1]))
    assert seen == set(range(NUM_CLASSES)), f"missing: {[CLASS_NAMES[c] for c in set(range(NUM_CLASSES)) - seen]}"


def test_plants_are_cut_out_pictures_not_cubes():
    """A flower covers a fraction of what a block in its cell covers (its picture has holes around stem and petals)."""
    def pixels(block):
        blocks = flat_world(SHAPE, GROUND)
        blocks[16, GROUND, 18] = BLOCK[block]
        _, seg = frame(make_state(blocks, (16.5, GROUND, 16.5), pitch=20.0))
        return (seg == CLASS[block]).sum()

    flower, cube = pixels("red_flower"), pixels("dirt")
    assert 0 < flower < 0.5 * cube


def test_water_is_a_surface_from_above_and_transparent_from_inside():
    blocks = flat_world(SHAPE, GROUND)
    blocks[10:23, GROUND - 2 : GROUND, 10:23] = BLOCK["water"]  # a pool two deep
    blocks[10:23, GROUND - 3, 10:23] = BLOCK["sand"]
    blocks[10:23, GROUND - 2 : GROUND + 2, 23] = BLOCK["stone"]  # the far bank is a stone wall
    rgb, seg = frame(make_state(blocks, (16.5, GROUND, 12.5), pitch=30.0))
    assert seg[H // 2, W // 2] == CLASS["water"]
    rgb, seg = frame(make_state(blocks, (16.5, GROUND - 2, 16.5)))  # standing on the pool's floor: eyes in water
    assert seg[H // 2, W // 2] == CLASS["stone"] and not (seg == CLASS["water"]).any()
    centre = rgb[H // 2, W // 2].astype(int)
    assert centre[2] > centre[0] + 40  # tinted blue


# ---------------------------------------------------------------------------------------------- batching
def test_vmap_over_states_matches_single_renders():
    def state(yaw, pitch):
        ahead = (16.5 - 3 * np.sin(np.radians(yaw)), GROUND, 16.5 + 4 * np.cos(np.radians(yaw)))
        return make_state(flat_world(SHAPE, GROUND), (16.5, GROUND, 16.5), yaw=yaw, pitch=pitch,
                          mobs=[("horse", ahead, yaw)])

    states = [state(yaw, pitch) for yaw, pitch in ((0.0, 0.0), (90.0, 10.0), (200.0, -15.0))]
    rgb, seg = frames(states)
    for i, state in enumerate(states):
        one_rgb, one_seg = frame(state)
        np.testing.assert_array_equal(seg[i], one_seg)
        assert np.abs(rgb[i].astype(int) - one_rgb).max() <= 1
    assert (seg == CLASS["horse"]).any(axis=(1, 2)).all()


def test_batch_of_other_views_differs_and_shows_the_sky():
    states = [make_state(flat_world(SHAPE, GROUND), AGENT, yaw=float(y), mobs=[("pig", (16.5, GROUND, 12.0), 0.0)])
              for y in (0, 90, 180)]
    _, seg = frames(states)
    np.testing.assert_array_equal(seg[1], frame(states[1])[1])
    assert not np.array_equal(seg[0], seg[2])  # different views differ
    assert (seg[0] == SKY_CLASS).any()  # a sky above the horizon


def test_tall_worlds_render_the_same():
    """A world taller than one packed column word (two opaque words and a plant word) renders identically."""
    blocks = flat_world(SHAPE, GROUND)
    blocks[12:20, GROUND : GROUND + 6, 22] = BLOCK["leaves"]
    blocks[15, GROUND, 19] = BLOCK["yellow_flower"]
    tall = np.zeros((SHAPE[0], 40, SHAPE[2]), np.uint8)
    tall[:, : SHAPE[1]] = blocks
    mobs = [("llama", (18.0, GROUND, 20.5), 120.0)]
    for pitch in (0.0, 25.0):
        _, low = frame(make_state(blocks, (16.5, GROUND, 16.5), pitch=pitch, mobs=mobs))
        _, high = frame(make_state(tall, (16.5, GROUND, 16.5), pitch=pitch, mobs=mobs))
        np.testing.assert_array_equal(high, low)
    # cells above y = 32 live in the second word: stand on a tower and look up at a roof there
    tall[16, : GROUND + 18, 16] = BLOCK["stone"]
    tall[12:22, 34, 18:24] = BLOCK["leaves"]
    state = make_state(tall, (16.5, GROUND + 18, 16.5), pitch=-40.0)
    _, up = frame(state)
    assert (up == CLASS["leaves"]).sum() >= 40
    assert (up == _reference(state)[0]).mean() >= 0.99


# --------------------------------------------------------------------------------------- reference caster
def _scene_from_terrain(biome: str, seed: int, yaw: float, pitch: float):
    """A generated world, cropped to the tests' world shape around a spawn column (one compile serves all tests),
    with four animals (one sheared) and a drop in front of the agent."""
    terrain = generate_terrain(jax.random.PRNGKey(seed), BIOME[biome], (48, SHAPE[1], 48))
    x, z = (int(c) for c in np.asarray(terrain.spawn_columns[0]))
    x0, z0 = int(np.clip(x - SHAPE[0] // 2, 0, 48 - SHAPE[0])), int(np.clip(z - SHAPE[2] // 2, 0, 48 - SHAPE[2]))
    blocks = np.asarray(terrain.blocks)[x0 : x0 + SHAPE[0], :, z0 : z0 + SHAPE[2]]
    ground = np.asarray(terrain.ground_height)[x0 : x0 + SHAPE[0], z0 : z0 + SHAPE[2]]
    pos = np.array([x - x0 + 0.5, ground[x - x0, z - z0], z - z0 + 0.5])
    fwd = np.array([-np.sin(np.radians(yaw)), 0.0, np.cos(np.radians(yaw))])
    side = np.array([fwd[2], 0.0, -fwd[0]])
    mobs = []
    for i, (ahead, lateral) in enumerate(((3.0, 0.5), (5.0, -2.0), (8.0, 2.5), (4.0, 3.5))):
        p = pos + ahead * fwd + lateral * side
        p[1] = ground[int(np.clip(p[0], 0, SHAPE[0] - 1)), int(np.clip(p[2], 0, SHAPE[2] - 1))]
        mobs.append((MOB_NAMES[(seed + 3 * i) % len(MOB_NAMES)], tuple(p), 37.0 * i + seed, i == 1))
    drops = [("log", tuple(pos + 2.0 * fwd + np.array([0.0, 0.3, 0.0])))]
    return make_state(blocks, pos, yaw=yaw, pitch=pitch, mobs=mobs, drops=drops)


def _reference(state, params=PARAMS):
    fields = lambda tree, names: {n: np.asarray(getattr(tree, n)) for n in names}  # noqa: E731
    eye = np.asarray(state.agent.pos) + np.array([0.0, R.EYE_HEIGHT, 0.0])
    mobs = fields(state.mobs, ("kind", "pos", "heading", "alive", "sheared"))
    return reference_render(np.asarray(state.blocks), mobs, fields(state.drops, ("pos", "alive")), eye,
                            float(state.agent.yaw), float(state.agent.pitch), params.image_height, params.image_width,
                            params.vertical_fov, params.view_distance)


@pytest.mark.parametrize("biome, seed, yaw, pitch", [("flower_forest", 1, 30.0, 12.0), ("river", 2, 250.0, 20.0),
                                                     ("flower_forest", 3, 130.0, -8.0)])
def test_agrees_with_the_reference_ray_caster(biome, seed, yaw, pitch):
    state = _scene_from_terrain(biome, seed, yaw, pitch)
    _, seg = frame(state)
    ref_seg, _ = _reference(state)
    agree = (seg == ref_seg).mean()
    assert agree >= 0.99, f"{agree:.4f} of pixels agree"
    assert len(np.unique(ref_seg)) >= 4  # the scene is not trivial


def test_agrees_with_the_reference_on_a_crowd_of_animals():
    mobs = [(name, (12.0 + 1.3 * i, GROUND, 21.0 + (i % 2) * 1.5), 40.0 * i) for i, name in enumerate(MOB_NAMES[:4])]
    blocks = flat_world(SHAPE, GROUND)
    blocks[15, GROUND, 19] = BLOCK["red_mushroom"]
    blocks[10:24, GROUND : GROUND + 3, 25] = BLOCK["log"]
    state = make_state(blocks, (15.5, GROUND, 15.5), yaw=-5.0, pitch=8.0, mobs=mobs,
                       drops=[("wool", (15.0, GROUND + 0.15, 18.0))])
    seg = frame(state)[1]
    ref_seg, ref_depth = _reference(state)
    assert (seg == ref_seg).mean() >= 0.99
    assert len({c for c in np.unique(ref_seg) if c >= CLASS["cow"]}) == 5  # four animals and the drop


# ---------------------------------------------------------------------------------------- hand-placed scenes
AGENT = (16.5, GROUND, 8.5)  # on the grass of a flat world, looking along +z at yaw 0


def test_a_block_in_the_empty_sky_lands_at_the_centre():
    blocks = np.zeros(SHAPE, np.uint8)
    blocks[16, 5, 14] = BLOCK["stone"]  # eye at y = 5.62, cell y in [5, 6): straight ahead at distance ~5.5
    mask = frame(make_state(blocks, AGENT))[1] == CLASS["stone"]
    assert mask.any()
    r, c = centroid(mask)
    assert abs(r - (H - 1) / 2) < 1.5 and abs(c - (W - 1) / 2) < 1.0
    right = centroid(frame(make_state(blocks, AGENT, yaw=20.0))[1] == CLASS["stone"])
    down = centroid(frame(make_state(blocks, AGENT, pitch=20.0))[1] == CLASS["stone"])
    assert right[1] < c - 2  # turning right moves what is ahead to the left of the image
    assert down[0] < r - 2  # looking down moves it up


def test_occlusion_between_blocks_and_animals_both_ways():
    blocks = flat_world(SHAPE, GROUND)
    blocks[15:18, 4:7, 11] = BLOCK["stone"]  # a wall 2.5 blocks ahead
    seg = frame(make_state(blocks, AGENT, mobs=[("cow", (16.5, GROUND, 14.5), 90.0)]))[1]
    assert not (seg == CLASS["cow"]).any() and (seg == CLASS["stone"]).any()  # the wall hides the cow
    blocks = flat_world(SHAPE, GROUND)
    blocks[15:18, 4:7, 16] = BLOCK["stone"]  # the wall behind the cow
    with_cow = frame(make_state(blocks, AGENT, mobs=[("cow", (16.5, GROUND, 12.5), 90.0)]))[1]
    without = frame(make_state(blocks, AGENT))[1]
    cow = with_cow == CLASS["cow"]
    assert cow.sum() >= 10 and (without[cow] == CLASS["stone"]).sum() >= 5  # the cow hides part of the wall
    assert np.array_equal(with_cow[~cow], without[~cow])


def test_every_block_animal_and_drop_is_drawn_as_its_class():
    """Each block as a wall ahead, each animal, a dropped item and the sky, one scene each."""
    seen = set()
    for name in BLOCK_NAMES[1:]:
        blocks = flat_world(SHAPE, GROUND)
        blocks[14:19, 4:7, 11:13] = BLOCK[name]
        seen |= set(np.unique(frame(make_state(blocks, AGENT))[1]).tolist())
    for name in MOB_NAMES:
        state = make_state(flat_world(SHAPE, GROUND), AGENT, pitch=20.0, mobs=[(name, (16.5, GROUND, 11.0), 90.0)])
        seen |= set(np.unique(frame(state)[1]).tolist())
    drop = make_state(flat_world(SHAPE, GROUND), AGENT, pitch=45.0, drops=[("wool", (16.5, GROUND + 0.125, 10.0))])
    seen |= set(np.unique(frame(drop)[1]).tolist())
    seen |= set(np.unique(frame(make_state(flat_world(SHAPE, GROUND), AGENT, pitch=-60.0))[1]).tolist())
    missing = [CLASS_NAMES[c] for c in range(len(CLASS_NAMES)) if c not in seen]
    assert not missing, f"never drawn: {missing}"


def _forest_scenes():
    forest = flat_world(SHAPE, GROUND)
    forest[20, 4:8, 14] = BLOCK["log"]
    forest[18:23, 8:10, 12:17] = BLOCK["leaves"]
    forest[14, 4, 12] = BLOCK["red_flower"]
    forest[17, 4, 11] = BLOCK["tall_grass"]
    forest[10:13, 3, 12:20] = BLOCK["water"]
    forest[13:15, 3, 16:19] = BLOCK["sand"]
    return [
        make_state(forest, AGENT, yaw=0.0, pitch=10.0,
                   mobs=[("cow", (15.0, 4.0, 13.0), 30.0), ("chicken", (18.0, 4.0, 11.5), 200.0)],
                   drops=[("wool", (16.5, 4.125, 10.5))]),
        make_state(forest, (12.5, 4.0, 20.5), yaw=150.0, pitch=25.0,
                   mobs=[("horse", (14.0, 4.0, 16.0), 90.0), ("spider", (11.0, 4.0, 17.0), 0.0)]),
        make_state(forest, AGENT, yaw=-30.0, pitch=-20.0, mobs=[("llama", (18.5, 4.0, 12.5), 270.0)]),
    ]


def test_hand_placed_forest_scenes_agree_with_the_reference():
    states = _forest_scenes()
    _, seg = frames(states)
    for i, state in enumerate(states):
        ref, _ = _reference(state)
        agree = (seg[i] == ref).mean()
        assert len(np.unique(ref)) >= 4, i  # the scene shows several things
        assert agree >= 0.99, f"scene {i}: only {agree:.1%} of pixels agree"
