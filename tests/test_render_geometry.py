"""The renderer: camera geometry, occlusion both ways, every class reachable, batching, and agreement with a plain
NumPy ray caster (tests/render_reference.py) on fixed scenes."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from copl_jax.world.blocks import BLOCK, BLOCK_NAMES
from copl_jax.world.classes import CLASS, CLASS_NAMES, SKY_CLASS
from copl_jax.world.mob_types import MOB_NAMES
from copl_jax.world.render import render
from render_reference import reference_render
from scenes import flat_world, make_params, make_state

H, W = 20, 32
_render = jax.jit(render)
AGENT = (16.5, 4.0, 8.5)  # on the grass of flat_world(), looking along +z at yaw 0


def _sky_scene():
    blocks = np.zeros((32, 16, 32), np.uint8)
    return blocks


def _centroid(mask):
    rows, cols = np.nonzero(mask)
    return rows.mean(), cols.mean()


def test_block_straight_ahead_lands_at_the_centre():
    blocks = _sky_scene()
    blocks[16, 5, 14] = BLOCK["stone"]  # eye at y = 5.62, cell y in [5, 6): straight ahead at distance ~5.5
    state = make_state(blocks, (16.5, 4.0, 8.5))
    _, seg = _render(state, make_params(H, W))
    mask = np.asarray(seg) == CLASS["stone"]
    assert mask.any()
    r, c = _centroid(mask)
    assert abs(r - (H - 1) / 2) < 1.5 and abs(c - (W - 1) / 2) < 1.0


def test_yaw_and_pitch_turn_the_image_the_right_way():
    blocks = _sky_scene()
    blocks[16, 5, 14] = BLOCK["stone"]
    params = make_params(H, W)
    base = _centroid(np.asarray(_render(make_state(blocks, (16.5, 4.0, 8.5)), params)[1]) == CLASS["stone"])
    right = _centroid(np.asarray(_render(make_state(blocks, (16.5, 4.0, 8.5), yaw=20.0), params)[1])
                      == CLASS["stone"])
    down = _centroid(np.asarray(_render(make_state(blocks, (16.5, 4.0, 8.5), pitch=20.0), params)[1])
                     == CLASS["stone"])
    assert right[1] < base[1] - 2  # turning right moves what is ahead to the left of the image
    assert down[0] < base[0] - 2  # looking down moves it up


def test_occlusion_between_blocks_and_animals_both_ways():
    params = make_params(H, W)
    blocks = flat_world()
    blocks[15:18, 4:7, 11] = BLOCK["stone"]  # a wall 2.5 blocks ahead
    behind = make_state(blocks, AGENT, mobs=[("cow", (16.5, 4.0, 14.5), 90.0)])
    seg = np.asarray(_render(behind, params)[1])
    assert not (seg == CLASS["cow"]).any() and (seg == CLASS["stone"]).any()  # wall hides the cow
    blocks = flat_world()
    blocks[15:18, 4:7, 16] = BLOCK["stone"]  # the wall behind the cow
    with_cow = np.asarray(_render(make_state(blocks, AGENT, mobs=[("cow", (16.5, 4.0, 12.5), 90.0)]), params)[1])
    without = np.asarray(_render(make_state(blocks, AGENT), params)[1])
    cow = with_cow == CLASS["cow"]
    assert cow.sum() >= 10 and (without[cow] == CLASS["stone"]).sum() >= 5  # the cow hides part of the wall
    assert np.array_equal(with_cow[~cow], without[~cow])


def _every_class_scenes():
    """Scenes that together show every class: each block as a wall ahead, each animal, a dropped item."""
    scenes = []
    for name in BLOCK_NAMES[1:]:
        blocks = flat_world()
        blocks[14:19, 4:7, 11:13] = BLOCK[name]
        scenes.append((f"block {name}", make_state(blocks, AGENT, pitch=0.0)))
    for name in MOB_NAMES:
        scenes.append((f"mob {name}", make_state(flat_world(), AGENT, pitch=20.0,
                                                  mobs=[(name, (16.5, 4.0, 11.0), 90.0)])))
    scenes.append(("drop", make_state(flat_world(), AGENT, pitch=45.0, drops=[("wool", (16.5, 4.125, 10.0))])))
    scenes.append(("sky", make_state(flat_world(), AGENT, pitch=-60.0)))
    return scenes


def test_every_class_is_reachable_in_seg():
    params = make_params(H, W)
    seen = set()
    for label, state in _every_class_scenes():
        seg = np.asarray(_render(state, params)[1])
        seen |= set(np.unique(seg).tolist())
    missing = [CLASS_NAMES[c] for c in range(len(CLASS_NAMES)) if c not in seen]
    assert not missing, f"never drawn: {missing}"


def test_batch_shapes_under_vmap():
    params = make_params(H, W)
    states = [make_state(flat_world(), AGENT, yaw=float(y), mobs=[("pig", (16.5, 4.0, 12.0), 0.0)])
              for y in (0, 90, 180)]
    batch = jax.tree.map(lambda *x: jnp.stack(x), *states)
    rgb, seg = jax.jit(jax.vmap(render, in_axes=(0, None)))(batch, params)
    chex.assert_shape(rgb, (3, H, W, 3))
    chex.assert_shape(seg, (3, H, W))
    assert rgb.dtype == jnp.uint8 and seg.dtype == jnp.int32
    one_rgb, one_seg = _render(states[1], params)
    np.testing.assert_array_equal(np.asarray(seg[1]), np.asarray(one_seg))
    assert not np.array_equal(np.asarray(seg[0]), np.asarray(seg[2]))  # different views differ
    assert (np.asarray(seg[0]) == SKY_CLASS).any()  # a sky above the horizon


def _reference_scenes():
    forest = flat_world()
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


@pytest.mark.parametrize("scene_index", range(3))
def test_matches_the_numpy_reference(scene_index):
    state = _reference_scenes()[scene_index]
    params = make_params(H, W)
    seg = np.asarray(_render(state, params)[1])
    mobs = {k: np.asarray(getattr(state.mobs, k)) for k in ("kind", "pos", "heading", "alive", "sheared")}
    drops = {k: np.asarray(getattr(state.drops, k)) for k in ("item", "pos", "alive")}
    eye = np.asarray(state.agent.pos) + np.array([0.0, 1.62, 0.0])
    ref, _ = reference_render(np.asarray(state.blocks), mobs, drops, eye, float(state.agent.yaw),
                              float(state.agent.pitch), H, W, fov=params.vertical_fov, view=params.view_distance)
    agree = (seg == ref).mean()
    assert len(np.unique(ref)) >= 4  # the scene shows several things
    assert agree >= 0.99, f"only {agree:.1%} of pixels agree"
