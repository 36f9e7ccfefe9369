"""A plain, slow, per-pixel reference ray caster for the renderer's geometry (segmentation and depth only).

It shares the renderer's *data* (box models, sprite masks, which blocks stop rays) but none of its algorithms:
rays come from the camera conventions written out again, voxels are walked cell by cell with the textbook 3-D
Amanatides-Woo DDA until the view distance, every plant cell's picture is tested, and every box of every live
animal and drop is slab-tested. No column words, packed records, crops or screen tiles.
"""

from __future__ import annotations

import math

import numpy as np

from copl_jax.world import render as R
from copl_jax.world.blocks import BLOCK
from copl_jax.world.classes import CLASS, SKY_CLASS
from copl_jax.world.mob_types import MOB, MOB_NAMES


def camera_basis(yaw: float, pitch: float):
    y, p = math.radians(yaw), math.radians(pitch)
    forward = np.array([-math.sin(y) * math.cos(p), -math.sin(p), math.cos(y) * math.cos(p)])
    right = np.array([-math.cos(y), 0.0, -math.sin(y)])
    up = np.cross(right, forward)
    return forward, right, up


def pixel_ray(i: int, j: int, height: int, width: int, fov: float, basis) -> np.ndarray:
    forward, right, up = basis
    tan_half = math.tan(math.radians(fov) / 2)
    x = (2 * (j + 0.5) / width - 1) * tan_half * width / height
    y = (1 - 2 * (i + 0.5) / height) * tan_half
    d = forward + x * right + y * up
    return d / np.linalg.norm(d)


def slab(origin, d, lo, hi):
    """Entry distance of the ray into the box [lo, hi] (None when missed or when the eye is inside)."""
    t_near, t_far = -math.inf, math.inf
    for a in range(3):
        if abs(d[a]) < 1e-12:
            if origin[a] < lo[a] or origin[a] > hi[a]:
                return None
            continue
        t0, t1 = (lo[a] - origin[a]) / d[a], (hi[a] - origin[a]) / d[a]
        t_near, t_far = max(t_near, min(t0, t1)), min(t_far, max(t0, t1))
    if t_near > t_far or t_near <= 0:
        return None
    return t_near


def sprite(block: int, cell, origin, d):
    """Hit distance on the plant picture in ``cell``, or None. The picture stands on the cell's vertical centre line
    and faces the ray: it is hit where the ray passes closest to that line, at horizontal offset u to the right."""
    centre = np.array([cell[0] + 0.5, cell[2] + 0.5])
    horizontal = np.array([d[0], d[2]])
    length = np.linalg.norm(horizontal)
    if length < 1e-3:
        return None
    to_centre = centre - np.array([origin[0], origin[2]])
    t = (to_centre @ horizontal) / length**2
    right = np.array([-horizontal[1], horizontal[0]]) / length  # the viewer's right, in (x, z)
    u = -(to_centre @ right)  # where the ray passes, to the right of the centre line
    v = origin[1] + d[1] * t - cell[1]
    if not (t > 0 and abs(u) < 0.5 and 0 <= v < 1):
        return None
    c = math.floor((u + 0.5) * R.SPRITE)
    r = R.SPRITE - 1 - math.floor(v * R.SPRITE)
    return t if R.SPRITE_MASK[block, r, c] else None


def voxel_hit(blocks, origin, d, view: float, underwater: bool):
    """(t, block) of the first visible voxel surface along the ray within ``view``, or (inf, 0)."""
    size = blocks.shape
    cell = [math.floor(c) for c in origin]
    step = [1 if c > 0 else -1 for c in d]
    t_max, t_delta = [], []
    for a in range(3):
        if abs(d[a]) < 1e-12:
            t_max.append(math.inf)
            t_delta.append(math.inf)
        else:
            boundary = cell[a] + (1 if d[a] > 0 else 0)
            t_max.append((boundary - origin[a]) / d[a])
            t_delta.append(abs(1 / d[a]))
    t_entry = 0.0
    while t_entry < view:
        if all(0 <= cell[a] < size[a] for a in range(3)):
            b = int(blocks[cell[0], cell[1], cell[2]])
            opaque = bool(R.RENDER_OPAQUE[b]) and not (underwater and b == BLOCK["water"])
            if opaque:
                return t_entry, b
            if R.BLOCK_CROSS_PLANT[b]:
                t = sprite(b, cell, origin, d)
                if t is not None and t < view:
                    return t, b
        a = int(np.argmin(t_max))
        t_entry = t_max[a]
        cell[a] += step[a]
        t_max[a] += t_delta[a]
    return math.inf, 0


def objects(mobs: dict, drops: dict):
    """(class id, model row, position, heading in degrees) of every live animal and drop."""
    out = []
    for kind, pos, heading, alive, sheared in zip(mobs["kind"], mobs["pos"], mobs["heading"], mobs["alive"],
                                                  mobs["sheared"]):
        if alive and kind >= 0:
            row = R.SHEARED_SHEEP_ROW if (kind == MOB["sheep"] and sheared) else int(kind)
            out.append((CLASS[MOB_NAMES[kind]], row, np.asarray(pos, float), float(heading)))
    for pos, alive in zip(drops["pos"], drops["alive"]):
        if alive:
            out.append((CLASS["item"], R.ITEM_ROW, np.asarray(pos, float), 0.0))
    return out


def object_hit(objs, origin, d, view: float):
    best_t, best_class = math.inf, SKY_CLASS
    for class_id, row, pos, heading in objs:
        h = math.radians(heading)
        left, forward = np.array([math.cos(h), 0, math.sin(h)]), np.array([-math.sin(h), 0, math.cos(h)])
        rel = origin - pos
        o = np.array([rel @ left, rel[1], rel @ forward])
        dl = np.array([d @ left, d[1], d @ forward])
        for lo, hi in zip(R.MODEL_BOX_LO[row], R.MODEL_BOX_HI[row]):
            if lo[0] >= R._FAR_BOX / 2:
                continue
            t = slab(o, dl, lo, hi)
            if t is not None and t < view and t < best_t:
                best_t, best_class = t, class_id
    return best_t, best_class


def reference_render(blocks, mobs: dict, drops: dict, eye, yaw, pitch, height, width, fov=70.0, view=24.0):
    """(seg int32[H, W], depth float64[H, W]) by brute force. mobs / drops: dicts of NumPy arrays (MobState and
    DropState fields)."""
    from copl_jax.world.classes import BLOCK_CLASS

    blocks = np.asarray(blocks)
    eye = np.asarray(eye, float)
    basis = camera_basis(float(yaw), float(pitch))
    cell = [math.floor(c) for c in eye]
    underwater = all(0 <= cell[a] < blocks.shape[a] for a in range(3)) and blocks[tuple(cell)] == BLOCK["water"]
    objs = objects(mobs, drops)
    seg = np.zeros((height, width), np.int32)
    depth = np.full((height, width), math.inf)
    for i in range(height):
        for j in range(width):
            d = pixel_ray(i, j, height, width, fov, basis)
            t_vox, b = voxel_hit(blocks, eye, d, view, underwater)
            t_obj, class_id = object_hit(objs, eye, d, view)
            if t_obj < t_vox:
                seg[i, j], depth[i, j] = class_id, t_obj
            elif t_vox < math.inf:
                seg[i, j], depth[i, j] = int(np.asarray(BLOCK_CLASS)[b]), t_vox
    return seg, depth
