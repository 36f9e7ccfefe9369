"""The object pass: animals as boxes in their own frame and dropped items as small cubes, slab-tested per screen
tile against the tile's few nearest objects, then coloured (patterns, faces, grain, face light)."""

from __future__ import annotations

from typing import NamedTuple

import chex
import jax.numpy as jnp
import numpy as np
from jax import lax

from copl_jax.world.blocks import NUM_ITEMS
from copl_jax.world.classes import ITEM_CLASS
from copl_jax.world.mob_types import MOB, NUM_MOB_KINDS
from copl_jax.world.render.assets import (_FAR_BOX, _LOOK_NOISE, _LOOK_PATTERN, _LOOK_SPOTS, BOX_LOOK, BOX_SECOND,
                                          ITEM_LOOK, ITEM_ROW, MAX_BOXES, MOB_CLASS, MODEL_BOUNDS_HI,
                                          MODEL_BOUNDS_LO, MODEL_BOX_HI, MODEL_BOX_LO, PATTERN_FACE, PATTERN_SPOTS,
                                          SHADE_BOTTOM, SHADE_TOP, SHADE_X, SHADE_Z, SHEARED_SHEEP_ROW)
from copl_jax.world.render.camera import Camera, _rays, project_points
from copl_jax.world.render.records import _field, _materialize, _pack_t, _safe_inv, _unpack_rgb, _unpack_t
from copl_jax.world.state import DropState, MobState

# Tuning knobs (docs/renderer.md): cost grows with each, quality shortcuts shrink with each.
_TILE_OBJECTS = 3  # objects tested per screen tile; a fourth object overlapping the same tile is not drawn there
_NEAR = 0.05  # objects closer than this to the eye plane get a whole-screen bounding rectangle

# object record: t (16 bits) | tile slot (3) | box (4) | local face axis (2)
_OBJ_SLOT, _OBJ_BOX, _OBJ_AXIS = 16, 19, 23
assert MAX_BOXES <= 16


class _Objects(NamedTuple):
    row: chex.Array  # int32[O], model row
    pos: chex.Array  # float32[O, 3]
    cos: chex.Array  # float32[O], of the heading
    sin: chex.Array
    visible: chex.Array  # bool[O]
    item: chex.Array  # int32[O] (drops)
    seg: chex.Array  # int32[O], class id


class _Tiles(NamedTuple):
    """The screen cut into rows x cols tiles of th x tw pixels, each with its nearest candidate objects."""

    shape: tuple[int, int, int, int]  # (rows, th, cols, tw): rows x cols tiles of th x tw pixels
    index: chex.Array  # int32[rows, cols, M], object slots, nearest first
    valid: chex.Array  # bool[rows, cols, M]


def _gather_objects(mobs: MobState, drops: DropState) -> _Objects:
    kind = jnp.clip(mobs.kind, 0, NUM_MOB_KINDS - 1)
    mob_row = jnp.where((kind == MOB["sheep"]) & mobs.sheared, SHEARED_SHEEP_ROW, kind)
    num_drops = drops.item.shape[0]
    heading = jnp.deg2rad(jnp.concatenate([mobs.heading.astype(jnp.float32), jnp.zeros((num_drops,), jnp.float32)]))
    return _Objects(
        row=jnp.concatenate([mob_row, jnp.full((num_drops,), ITEM_ROW, jnp.int32)]).astype(jnp.int32),
        pos=jnp.concatenate([mobs.pos, drops.pos]).astype(jnp.float32),
        cos=jnp.cos(heading),
        sin=jnp.sin(heading),
        visible=jnp.concatenate([mobs.alive & (mobs.kind >= 0), drops.alive]),
        item=jnp.concatenate([jnp.zeros_like(kind), jnp.clip(drops.item, 0, NUM_ITEMS - 1)]).astype(jnp.int32),
        seg=jnp.concatenate([jnp.asarray(MOB_CLASS)[kind], jnp.full((num_drops,), ITEM_CLASS, jnp.int32)]),
    )


def _to_local(vx, vy, vz, cos, sin):
    """World vector -> (a, y, b) in the frame whose forward is (-sin, 0, cos) and left (cos, 0, sin)."""
    return vx * cos + vz * sin, vy, -vx * sin + vz * cos


def _tile_size(n: int) -> int:
    """Tile side in pixels: the largest divisor of n up to 8 (small enough that few objects share a tile)."""
    return max(t for t in range(1, min(8, n) + 1) if n % t == 0)


def _tiles(objs: _Objects, cam: Camera, view: float) -> _Tiles:
    """Per screen tile the ``_TILE_OBJECTS`` nearest objects whose projected bounding box touches it."""
    th, tw = _tile_size(cam.height), _tile_size(cam.width)
    rows, cols = cam.height // th, cam.width // tw
    slots = min(_TILE_OBJECTS, objs.row.shape[0], 8)  # the object record holds 3-bit slots
    rel = cam.eye - objs.pos
    blo = jnp.asarray(MODEL_BOUNDS_LO)[objs.row]
    bhi = jnp.asarray(MODEL_BOUNDS_HI)[objs.row]
    corners = []
    for pick_a in (blo[:, 0], bhi[:, 0]):
        for pick_y in (blo[:, 1], bhi[:, 1]):
            for pick_b in (blo[:, 2], bhi[:, 2]):
                # local -> world: a along left (cos, 0, sin), b along forward (-sin, 0, cos)
                wx = objs.pos[:, 0] + pick_a * objs.cos - pick_b * objs.sin
                wz = objs.pos[:, 2] + pick_a * objs.sin + pick_b * objs.cos
                corners.append(jnp.stack([wx, objs.pos[:, 1] + pick_y, wz], axis=-1))
    row, col, depth = project_points(cam, jnp.stack(corners, axis=1))  # [O, 8]
    # a corner near or behind the eye plane: the projection is unbounded, so the box may cover any tile
    near = jnp.min(depth, axis=1) < _NEAR
    r0 = jnp.where(near, -1e9, jnp.min(row, axis=1) - 1.0)
    r1 = jnp.where(near, 1e9, jnp.max(row, axis=1) + 1.0)
    c0 = jnp.where(near, -1e9, jnp.min(col, axis=1) - 1.0)
    c1 = jnp.where(near, 1e9, jnp.max(col, axis=1) + 1.0)
    radius = jnp.sqrt(jnp.sum(jnp.maximum(jnp.abs(blo), jnp.abs(bhi)) ** 2, axis=-1))
    dist = jnp.sqrt(jnp.sum(rel * rel, axis=-1))
    candidate = objs.visible & (jnp.max(depth, axis=1) > 0) & (dist < view + radius)
    tr0 = (np.arange(rows) * th).astype(np.float32)[:, None, None]
    tc0 = (np.arange(cols) * tw).astype(np.float32)[None, :, None]
    overlap = (r0 <= tr0 + th - 1) & (r1 >= tr0) & (c0 <= tc0 + tw - 1) & (c1 >= tc0) & candidate  # [rows, cols, O]
    score, index = lax.top_k(jnp.where(overlap, -dist, -jnp.inf), slots)
    return _Tiles((rows, th, cols, tw), index, score > -jnp.inf)


def _tile(x, tiles: _Tiles):
    """A per-tile value [rows, cols] spread over its pixels, as [rows, 1, W] for pixel arrays [rows, th, W].

    The image width stays the minor axis, so vector lanes run along image rows rather than across a tile's few
    columns (narrower tiles ran the object pass slower; 8 is half an AVX-512 register)."""
    return jnp.repeat(x, tiles.shape[3], axis=1)[:, None, :]


def _to_tiles(x: chex.Array, tiles: _Tiles) -> chex.Array:
    """[H, W] -> [rows, th, W]: image rows grouped by tile row (a reshape)."""
    rows, th, cols, tw = tiles.shape
    return x.reshape(rows, th, cols * tw)


def _from_tiles(x: chex.Array, tiles: _Tiles) -> chex.Array:
    rows, th, cols, tw = tiles.shape
    return x.reshape(rows * th, cols * tw)


def _slot_frames(objs: _Objects, cam: Camera, tiles: _Tiles):
    """Per tile slot: (cos, sin, eye in the object's frame [rows, cols, 3]) for each of the M slots."""
    rel = cam.eye - objs.pos
    origin_local = jnp.stack(_to_local(rel[:, 0], rel[:, 1], rel[:, 2], objs.cos, objs.sin), axis=-1)  # [O, 3]
    out = []
    for m in range(tiles.index.shape[-1]):
        idx = tiles.index[..., m]
        out.append((objs.cos[idx], objs.sin[idx], origin_local[idx]))
    return out


def _trace_objects(objs: _Objects, cam: Camera, tiles: _Tiles, view: float) -> chex.Array:
    """Object records uint32[H, W]: the nearest box hit among each tile's candidate objects."""
    box_lo, box_hi = jnp.asarray(MODEL_BOX_LO), jnp.asarray(MODEL_BOX_HI)
    frames = _slot_frames(objs, cam, tiles)

    def trace():
        dx, dy, dz = (_to_tiles(c, tiles) for c in _rays(cam))
        best_t = jnp.full(dx.shape, jnp.inf)
        best = jnp.zeros(dx.shape, jnp.uint32)  # slot | box | axis, already shifted
        for m, (cos, sin, o) in enumerate(frames):
            row = objs.row[tiles.index[..., m]]
            la, ly, lb = _to_local(dx, dy, dz, _tile(cos, tiles), _tile(sin, tiles))
            inv = (_safe_inv(la), _safe_inv(ly), _safe_inv(lb))
            # box faces relative to the eye in the object's frame: [rows, cols, B, 3]; invalid slots stay far away
            ok = tiles.valid[..., m, None, None]
            rel_lo = jnp.where(ok, box_lo[row] - o[:, :, None, :], _FAR_BOX)
            rel_hi = jnp.where(ok, box_hi[row] - o[:, :, None, :], _FAR_BOX)
            for j in range(MAX_BOXES):
                near, far = [], []
                for a in range(3):
                    t0 = _tile(rel_lo[:, :, j, a], tiles) * inv[a]
                    t1 = _tile(rel_hi[:, :, j, a], tiles) * inv[a]
                    near.append(jnp.minimum(t0, t1))
                    far.append(jnp.maximum(t0, t1))
                t_near = jnp.maximum(jnp.maximum(near[0], near[1]), near[2])
                t_far = jnp.minimum(jnp.minimum(far[0], far[1]), far[2])
                hit = (t_near <= t_far) & (t_near > 0) & (t_near < jnp.minimum(best_t, view))
                axis = jnp.where(near[0] >= jnp.maximum(near[1], near[2]), 0, jnp.where(near[1] >= near[2], 1, 2))
                info = jnp.uint32((m << _OBJ_SLOT) | (j << _OBJ_BOX)) | (axis.astype(jnp.uint32) << _OBJ_AXIS)
                best_t = jnp.where(hit, t_near, best_t)
                best = jnp.where(hit, info, best)
        return _from_tiles(_pack_t(best_t, view) | best, tiles)

    return _materialize(trace, cam.eye[0], (cam.height, cam.width))


def _hash3(x, y, z) -> chex.Array:
    """Deterministic pseudo-random value in [0, 1) per integer lattice point."""
    s = jnp.sin(x * 12.9898 + y * 78.233 + z * 37.719) * 43758.5453
    return s - jnp.floor(s)


def _colour_objects(record, objs: _Objects, cam: Camera, tiles: _Tiles, view: float) -> chex.Array:
    """uint32[H, W]: r | g << 8 | b << 16 | class id << 24 of the object surface in each object record (unfogged).

    Works in tile layout: a pixel's object and box are picked with selects among its tile's few candidates, which
    XLA:CPU does far faster than gathering the same values from tables."""
    frames = _slot_frames(objs, cam, tiles)
    rec = _to_tiles(record, tiles)
    slot, box, axis = _field(rec, _OBJ_SLOT, 3), _field(rec, _OBJ_BOX, 4), _field(rec, _OBJ_AXIS, 2)
    t = jnp.minimum(_unpack_t(rec, view), view)
    dx, dy, dz = (_to_tiles(c, tiles) for c in _rays(cam))
    look = jnp.zeros(rec.shape, jnp.uint32)
    second = jnp.zeros(rec.shape, jnp.uint32)
    lo_a, lo_y = jnp.zeros(rec.shape), jnp.zeros(rec.shape)
    inv_a, inv_y = jnp.ones(rec.shape), jnp.ones(rec.shape)
    cos, sin = jnp.ones(rec.shape), jnp.zeros(rec.shape)
    oa, oy, ob = jnp.zeros(rec.shape), jnp.zeros(rec.shape), jnp.zeros(rec.shape)
    seg = jnp.zeros(rec.shape, jnp.int32)
    seed = jnp.zeros(rec.shape)
    for m, (c_m, s_m, o_m) in enumerate(frames):
        idx = tiles.index[..., m]
        row = objs.row[idx]
        looks = jnp.asarray(BOX_LOOK)[row]  # [rows, cols, B]
        looks = looks.at[..., 0].set(jnp.where(row == ITEM_ROW, jnp.asarray(ITEM_LOOK)[objs.item[idx]], looks[..., 0]))
        seconds = jnp.asarray(BOX_SECOND)[row]
        lo = jnp.asarray(MODEL_BOX_LO)[row]  # [rows, cols, B, 3]
        size = jnp.maximum(jnp.asarray(MODEL_BOX_HI)[row] - lo, 1e-6)
        here = slot == m
        cos, sin = jnp.where(here, _tile(c_m, tiles), cos), jnp.where(here, _tile(s_m, tiles), sin)
        oa, oy, ob = (jnp.where(here, _tile(o_m[..., a], tiles), v) for a, v in enumerate((oa, oy, ob)))
        seg = jnp.where(here, _tile(objs.seg[idx], tiles), seg)
        seed = jnp.where(here, _tile(idx.astype(jnp.float32) * 1.7, tiles), seed)
        for j in range(MAX_BOXES):
            pick = here & (box == j)
            look = jnp.where(pick, _tile(looks[..., j], tiles), look)
            second = jnp.where(pick, _tile(seconds[..., j], tiles), second)
            lo_a = jnp.where(pick, _tile(lo[..., j, 0], tiles), lo_a)
            lo_y = jnp.where(pick, _tile(lo[..., j, 1], tiles), lo_y)
            inv_a = jnp.where(pick, _tile(1.0 / size[..., j, 0], tiles), inv_a)
            inv_y = jnp.where(pick, _tile(1.0 / size[..., j, 1], tiles), inv_y)
    da, dly, db = _to_local(dx, dy, dz, cos, sin)
    # the hit point in the object's frame, moved 0.01 inside across the entered face so that the texture lattice
    # does not flicker where a face lies on a lattice plane
    pa, py, pb = (
        o + d * t + jnp.where(axis == a, jnp.where(d > 0, 0.01, -0.01), 0.0)
        for a, (o, d) in enumerate(((oa, da), (oy, dly), (ob, db)))
    )
    pattern = _field(look, _LOOK_PATTERN, 2)
    spots = _hash3(*(jnp.floor(q * 2.6 + 0.37 + seed) for q in (pa, py, pb))) * 16.0 < _field(look, _LOOK_SPOTS, 4)
    u, v = (pa - lo_a) * inv_a, (py - lo_y) * inv_y
    front = (axis == 2) & (db < 0)  # entered through the +b face, i.e. looking at the face from the front
    eyes = front & (v > 0.52) & (v < 0.74) & (((u > 0.12) & (u < 0.32)) | ((u > 0.68) & (u < 0.88)))
    marked = ((pattern == PATTERN_SPOTS) & spots) | ((pattern == PATTERN_FACE) & eyes)
    noise = _field(look, _LOOK_NOISE, 2).astype(jnp.float32) * 0.04
    grain = 1.0 + noise * (2.0 * _hash3(*(jnp.floor(q * 10.0) for q in (pa, py, pb))) - 1.0)
    # face normal in the world -> Minecraft's face light
    na, nb = jnp.where(axis == 0, 1.0, 0.0), jnp.where(axis == 2, 1.0, 0.0)
    nx, nz = na * cos - nb * sin, na * sin + nb * cos
    shade = jnp.where(axis == 1, jnp.where(dly < 0, SHADE_TOP, SHADE_BOTTOM), SHADE_X * nx * nx + SHADE_Z * nz * nz)
    colour = jnp.where(marked, second, look)
    packed = seg.astype(jnp.uint32) << 24
    for ch, c in enumerate(_unpack_rgb(colour)):
        packed = packed | (jnp.clip(jnp.round(c * grain * shade * 255.0), 0, 255).astype(jnp.uint32) << (8 * ch))
    return _from_tiles(packed, tiles)
