"""The voxel pass: each ray walks the (x, z) columns it crosses (a 2-D DDA over bit-packed column words), meets
plants as billboards, and ends in one voxel record per pixel (distance, block, face, sprite texel)."""

from __future__ import annotations

from typing import NamedTuple

import chex
import jax.numpy as jnp
from jax import lax

from copl_jax.world.blocks import NUM_BLOCKS
from copl_jax.world.render.assets import PLANT_KIND, SPRITE, sprite_mask
from copl_jax.world.render.records import _T_NONE, _field, _pack_t, _safe_inv

# Tuning knobs (docs/renderer.md): cost grows with each, quality shortcuts shrink with each.
_UNROLL = 4  # DDA steps fused per loop iteration: XLA:CPU emits slow code for fusions with many gathers
_CHUNK_RAYS = 512  # rays per environment traced together: small enough to stay in cache
_EARLY_EXIT = True  # a chunk stops as soon as all its rays are done (rows looking at the ground finish early)
_BIG = 1e30  # "never" for ray parameters of axis-parallel rays

# A column record is the opaque bit set of its cells plus its plant (height and kind). Worlds up to _PACKED_HEIGHT
# tall keep all of it in one uint32 (one gather per column visit); taller ones use ceil(Y / 32) opaque words and a
# plant word. One plant per column is drawn (the highest); terrain never stacks them.
_PACKED_HEIGHT = 24
_PLANT_Y_SHIFT, _PLANT_KIND_SHIFT = 24, 29  # packed word: opaque bits 0-23 | plant y + 1 (5 bits) | plant kind (3)
_PLANT_KIND_LUT = [sum(int(PLANT_KIND[b]) << (3 * (b - 10 * k)) for b in range(10 * k, min(10 * k + 10, NUM_BLOCKS)))
                   for k in range((NUM_BLOCKS + 9) // 10)]  # 3-bit plant kind per block id, ten ids per word
# voxel record: t (16 bits) | block (5) | face axis (2) | sprite (1) | sprite texel row (4) | column (4)
_VOX_BLOCK, _VOX_AXIS, _VOX_SPRITE, _VOX_ROW, _VOX_COL = 16, 21, 23, 24, 28
assert NUM_BLOCKS <= 32 and SPRITE == 16


def _column_words(crop: chex.Array, opaque_bits: chex.Array) -> chex.Array:
    """uint32[K, Cx, Cz] column records of ``crop`` uint8[Cx, Y, Cz]; ``opaque_bits`` has bit b set for the block ids
    that stop rays. K = 1 (packed) when Y <= _PACKED_HEIGHT, else ceil(Y / 32) opaque words and a plant word."""
    size_y = crop.shape[1]
    b = crop.astype(jnp.uint32)
    opaque = (opaque_bits >> b) & jnp.uint32(1)  # [Cx, Y, Cz]
    lut = jnp.asarray(_PLANT_KIND_LUT[0], jnp.uint32)
    for k, word in enumerate(_PLANT_KIND_LUT[1:], start=1):
        lut = jnp.where(b >= 10 * k, jnp.uint32(word), lut)
    kind = ((lut >> (3 * (b % 10))) & jnp.uint32(7)).astype(jnp.int32)
    ys = jnp.arange(size_y, dtype=jnp.int32)[None, :, None]
    plant = jnp.max(jnp.where(kind > 0, (ys + 1) * 8 + kind, 0), axis=1).astype(jnp.uint32)  # highest plant
    plant_y1, plant_kind = plant >> 3, plant & jnp.uint32(7)
    words = []
    for w in range((size_y + 31) // 32):
        part = opaque[:, 32 * w : 32 * (w + 1)]
        shifts = jnp.arange(part.shape[1], dtype=jnp.uint32)[None, :, None]
        words.append(jnp.sum(part << shifts, axis=1, dtype=jnp.uint32))
    if size_y <= _PACKED_HEIGHT:
        return (words[0] | (plant_y1 << _PLANT_Y_SHIFT) | (plant_kind << _PLANT_KIND_SHIFT))[None]
    return jnp.stack(words + [plant_y1 | (plant_kind << 8)])


# tracer hit: padded-crop column index (14 bits) | cell y (9) | face axis (2) | sprite (1); _NO_HIT: none yet
_HIT_Y, _HIT_AXIS, _HIT_SPRITE = 14, 23, 25
_NO_HIT = 0xFFFFFFFF


class _Billboard(NamedTuple):
    """Per-ray constants of the plant-billboard test, so a column visit costs a few multiply-adds."""

    t_x: chex.Array  # t of the closest approach to a cell's centre line = t_x * cx + t_z * cz + t_0
    t_z: chex.Array
    t_0: chex.Array
    c_x: chex.Array  # texel column + its fraction = c_x * cx + c_z * cz + c_0 (the viewer's left is column 0)
    c_z: chex.Array
    c_0: chex.Array
    v_0: chex.Array  # SPRITE * (eye height - cell y) + v_t * t = texel height above the cell's floor
    v_t: chex.Array
    ok: chex.Array  # bool: the ray is not vertical


def _billboard_rays(origin, dx, dy, dz) -> _Billboard:
    h2 = dx * dx + dz * dz
    inv_h2 = 1.0 / jnp.maximum(h2, 1e-12)
    inv_h = jnp.sqrt(inv_h2)
    ax, az = 0.5 - origin[0], 0.5 - origin[2]  # a cell's centre line relative to the eye is (cx + ax, cz + az)
    # closest approach: t = ((cx + ax) dx + (cz + az) dz) / h2;
    # offset to the viewer's right: ((cx + ax) dz - (cz + az) dx) / h
    return _Billboard(
        t_x=dx * inv_h2,
        t_z=dz * inv_h2,
        t_0=(ax * dx + az * dz) * inv_h2,
        c_x=SPRITE * dz * inv_h,
        c_z=-SPRITE * dx * inv_h,
        c_0=SPRITE * (ax * dz - az * dx) * inv_h + SPRITE / 2,
        v_0=jnp.full_like(dx, SPRITE * origin[1]),
        v_t=SPRITE * dy,
        ok=h2 > 1e-6,
    )


def _billboard(rays: _Billboard, kind, cx, cy, cz):
    """Ray vs the plant billboard of cell (cx, cy, cz) (int32): (t, hit, texel row, texel column). The picture
    stands on the cell's vertical centre line and turns to face the ray, so it is met at the closest approach."""
    fx, fz = cx.astype(jnp.float32), cz.astype(jnp.float32)
    t = rays.t_x * fx + rays.t_z * fz + rays.t_0
    c = jnp.floor(rays.c_x * fx + rays.c_z * fz + rays.c_0).astype(jnp.int32)
    r = SPRITE - 1 - jnp.floor(rays.v_0 - SPRITE * cy.astype(jnp.float32) + rays.v_t * t).astype(jnp.int32)
    inside = (t > 0) & (c.astype(jnp.uint32) < SPRITE) & (r.astype(jnp.uint32) < SPRITE) & rays.ok
    return t, inside & sprite_mask(kind, r, c, jnp), r, c


def _trace_columns(words, origin, dx, dy, dz, view: float, size_y: int, steps: int) -> chex.Array:
    """First visible voxel surface along each ray: a 2-D DDA over the (x, z) columns, ``steps`` columns per ray.

    words: uint32[K, Cx, Cz] (``_column_words``); origin: float32[3] in crop coordinates; dx, dy, dz: float32[R]
    unit directions. Returns uint32[R] hits: the first visible cell (``_HIT_*`` fields, column index in the crop
    padded by one) or _NO_HIT. The distance is recomputed from the cell afterwards, exactly. Only one carried array
    depends on the data, so XLA keeps the loop body to one expensive fusion.
    """
    # An empty one-column border: rays outside the crop read it (clipped index) instead of testing bounds.
    words = jnp.pad(words, ((0, 0), (1, 1), (1, 1)))
    origin = origin + jnp.array([1.0, 0.0, 1.0], jnp.float32)
    num_words, size_x, size_z = words.shape
    assert size_x * size_z < (1 << _HIT_Y) and size_y <= (1 << (_HIT_AXIS - _HIT_Y)), "hit fields too narrow"
    packed = size_y <= _PACKED_HEIGHT
    flat = [words[w].reshape(-1) for w in range(num_words)]
    n = dx.shape[0]
    par_x, par_z = jnp.abs(dx) < 1e-7, jnp.abs(dz) < 1e-7
    inv_x, inv_z = _safe_inv(dx), _safe_inv(dz)
    inv_y = _safe_inv(dy)
    delta_x = jnp.where(par_x, _BIG, jnp.abs(inv_x))
    delta_z = jnp.where(par_z, _BIG, jnp.abs(inv_z))
    step_x = jnp.where(dx > 0, 1, -1)
    step_z = jnp.where(dz > 0, 1, -1)
    descending = dy < 0
    plants = _billboard_rays(origin, dx, dy, dz)
    cx0 = jnp.floor(origin[0]).astype(jnp.int32)
    cz0 = jnp.floor(origin[2]).astype(jnp.int32)
    # ray parameter of the next x (z) column boundary
    t_x = jnp.where(par_x, _BIG, ((cx0 + (dx > 0)).astype(jnp.float32) - origin[0]) * inv_x)
    t_z = jnp.where(par_z, _BIG, ((cz0 + (dz > 0)).astype(jnp.float32) - origin[2]) * inv_z)
    full = jnp.uint32(0xFFFFFFFF)

    def first_opaque(word_list, lo, hi):
        """(y, found) of the first opaque cell in travel order within [lo, hi]. Shifts by >= 32 give 0 in XLA,
        which empties out-of-range masks without extra tests."""
        y, found = jnp.zeros(lo.shape, jnp.int32), jnp.zeros(lo.shape, bool)
        for w, bits in enumerate(word_list):
            base = 32 * w
            mask = (full >> (31 - jnp.minimum(hi - base, 31)).astype(jnp.uint32)) & (
                full << jnp.maximum(lo - base, 0).astype(jnp.uint32)
            )
            h = bits & mask
            # rising rays want the lowest set bit: isolate it, then one clz serves both directions
            h = jnp.where(descending, h, h & (~h + jnp.uint32(1)))
            y_w = base + 31 - lax.clz(h).astype(jnp.int32)
            found_w = h != 0
            take = found_w & (descending | ~found)  # falling: the highest word wins; rising: the lowest
            y = jnp.where(take, y_w, y)
            found = found | found_w
        return y, found

    def visit(state):
        cx, cz, t_x, t_z, hit = state
        # the ray is inside column (cx, cz) for t in [t_in, t_out]; the last boundary crossed tells the side face
        back_x, back_z = t_x - delta_x, t_z - delta_z
        t_in = jnp.maximum(jnp.maximum(back_x, back_z), 0.0)
        t_out = jnp.minimum(jnp.minimum(t_x, t_z), view)
        y_in = jnp.floor(origin[1] + dy * t_in).astype(jnp.int32)
        y_out = jnp.floor(origin[1] + dy * t_out).astype(jnp.int32)
        lo, hi = jnp.minimum(y_in, y_out), jnp.maximum(y_in, y_out)
        col = jnp.clip(cx, 0, size_x - 1) * size_z + jnp.clip(cz, 0, size_z - 1)
        here = [flat[w][col] for w in range(num_words)]
        if packed:
            opaque_words = [here[0] & jnp.uint32((1 << _PACKED_HEIGHT) - 1)]
            plant_y = ((here[0] >> _PLANT_Y_SHIFT) & jnp.uint32(31)).astype(jnp.int32) - 1
            kind = (here[0] >> _PLANT_KIND_SHIFT).astype(jnp.int32)
        else:
            opaque_words = here[:-1]
            plant_y = (here[-1] & jnp.uint32(255)).astype(jnp.int32) - 1
            kind = (here[-1] >> 8).astype(jnp.int32)
        y_hit, found = first_opaque(opaque_words, lo, hi)
        side = y_hit == y_in  # the cell the ray entered the column in: hit on a side face at t_in
        t_face = ((y_hit + descending).astype(jnp.float32) - origin[1]) * inv_y
        t_opaque = jnp.where(found, jnp.where(side, t_in, t_face), jnp.inf)
        axis = jnp.where(side, jnp.where(back_x > back_z, 0, 2), 1)
        t_plant, on_plant, _, _ = _billboard(plants, kind, cx, plant_y, cz)
        plant_first = on_plant & (t_plant < t_opaque)
        col_bits = col.astype(jnp.uint32)
        new = jnp.where(
            plant_first,
            col_bits | (plant_y.astype(jnp.uint32) << _HIT_Y) | jnp.uint32(1 << _HIT_SPRITE),
            col_bits | (y_hit.astype(jnp.uint32) << _HIT_Y) | (axis.astype(jnp.uint32) << _HIT_AXIS),
        )
        # keep the first hit (past the view distance the y-range runs backwards and would give false ones)
        first = (hit == jnp.uint32(_NO_HIT)) & (t_in < view) & (plant_first | found)
        hit = jnp.where(first, new, hit)
        x_next = t_x < t_z
        cx = jnp.where(x_next, cx + step_x, cx)
        cz = jnp.where(x_next, cz, cz + step_z)
        t_x = jnp.where(x_next, t_x + delta_x, t_x)
        t_z = jnp.where(x_next, t_z, t_z + delta_z)
        return cx, cz, t_x, t_z, hit

    def body(state):
        for _ in range(_UNROLL):
            state = visit(state)
        return state

    init = (jnp.full((n,), cx0), jnp.full((n,), cz0), t_x, t_z, jnp.full((n,), _NO_HIT, jnp.uint32))
    iterations = -(-steps // _UNROLL)
    if _EARLY_EXIT:
        # a rising ray above the tallest column of the crop can meet nothing more
        if packed:
            heights = [32 - lax.clz(words[0] & jnp.uint32((1 << _PACKED_HEIGHT) - 1)).astype(jnp.int32),
                       ((words[0] >> _PLANT_Y_SHIFT) & jnp.uint32(31)).astype(jnp.int32)]
        else:
            heights = [jnp.where(words[w] != 0, 32 * w + 32 - lax.clz(words[w]).astype(jnp.int32), 0)
                       for w in range(num_words - 1)] + [(words[-1] & jnp.uint32(255)).astype(jnp.int32)]
        top = jnp.max(jnp.stack([jnp.max(h) for h in heights])).astype(jnp.float32)

        def cond(carry):
            i, (cx, cz, t_x, t_z, hit) = carry
            t_in = jnp.maximum(jnp.maximum(t_x - delta_x, t_z - delta_z), 0.0)
            y = origin[1] + dy * t_in
            gone = ((y >= top) & ~descending) | ((y < 0) & descending)  # above everything, or below the world
            return (i < iterations) & jnp.any((hit == jnp.uint32(_NO_HIT)) & (t_in < view) & ~gone)

        _, final = lax.while_loop(cond, lambda c: (c[0] + 1, body(c[1])), (0, init))
    else:
        final = lax.fori_loop(0, iterations, lambda _, st: body(st), init)
    return final[4]


def _resolve_hits(hit, crop, origin, dx, dy, dz, view: float) -> chex.Array:
    """Voxel records uint32[R] (distance, block, face, sprite texel) of the tracer's hits uint32[R]."""
    size_x, size_y, size_z = crop.shape
    col = _field(hit, 0, _HIT_Y)
    x, z = col // (size_z + 2) - 1, col % (size_z + 2) - 1  # the tracer's crop has a one-column border
    y = _field(hit, _HIT_Y, _HIT_AXIS - _HIT_Y)
    axis = _field(hit, _HIT_AXIS, 2)
    sprite = _field(hit, _HIT_SPRITE, 1) == 1
    x, y, z = jnp.clip(x, 0, size_x - 1), jnp.clip(y, 0, size_y - 1), jnp.clip(z, 0, size_z - 1)
    block = crop.reshape(-1)[(x * size_y + y) * size_z + z].astype(jnp.int32)
    # distance: entry into the unit cell (slab test), or the plant billboard's closest approach
    cell = (x.astype(jnp.float32), y.astype(jnp.float32), z.astype(jnp.float32))
    near = []
    for a, d in enumerate((dx, dy, dz)):
        inv = _safe_inv(d)
        near.append(jnp.minimum((cell[a] - origin[a]) * inv, (cell[a] + 1.0 - origin[a]) * inv))
    t_cell = jnp.maximum(jnp.maximum(jnp.maximum(near[0], near[1]), near[2]), 0.0)
    t_plant, _, r, c = _billboard(_billboard_rays(origin, dx, dy, dz), jnp.asarray(PLANT_KIND)[block], x, y, z)
    t = jnp.where(sprite, t_plant, t_cell)
    record = (
        _pack_t(t, view)
        | (block.astype(jnp.uint32) << _VOX_BLOCK)
        | (axis.astype(jnp.uint32) << _VOX_AXIS)
        | (sprite.astype(jnp.uint32) << _VOX_SPRITE)
        | (jnp.clip(r, 0, SPRITE - 1).astype(jnp.uint32) << _VOX_ROW)
        | (jnp.clip(c, 0, SPRITE - 1).astype(jnp.uint32) << _VOX_COL)
    )
    return jnp.where((hit != jnp.uint32(_NO_HIT)) & (t <= view), record, jnp.uint32(_T_NONE))


def _trace_rows(words, origin, dx, dy, dz, view: float, size_y: int, steps: int, width: int) -> chex.Array:
    """float32[R] tracer hits of rays float32[R] laid out as image rows, traced a band of rows at a time so that
    each band's loop state stays in cache and the band stops once all its rays are done."""
    height = dx.shape[0] // width
    rows = max(1, min(height, _CHUNK_RAYS // width))
    while height % rows:
        rows -= 1
    chunks = height // rows
    if chunks == 1:
        return _trace_columns(words, origin, dx, dy, dz, view, size_y, steps)
    hits = lax.map(
        lambda ray: _trace_columns(words, origin, *ray, view, size_y, steps),
        tuple(c.reshape(chunks, rows * width) for c in (dx, dy, dz)),
    )
    return hits.reshape(-1)
