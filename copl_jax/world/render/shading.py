"""Shading: the voxel surface's texel and face light, the nearer of the voxel and object hits per pixel, fog
toward the sky gradient and the underwater tint, packed as r | g << 8 | b << 16 | class id << 24."""

from __future__ import annotations

import chex
import jax.numpy as jnp

from copl_jax.world.classes import SKY_CLASS
from copl_jax.world.render.assets import (BLOCK_CLASS, BLOCK_TEXTURE_RGB, FACE_BOTTOM, FACE_SIDE, FACE_TOP,
                                          FOG_START, SHADE_BOTTOM, SHADE_TOP, SHADE_X, SHADE_Z, SKY_HORIZON,
                                          SKY_ZENITH, SPRITE, SPRITE_RGB_WORD, TEX, UNDERWATER, UNDERWATER_FOG)
from copl_jax.world.render.camera import Camera, _rays
from copl_jax.world.render.records import _field, _unpack_rgb, _unpack_t
from copl_jax.world.render.voxels import _VOX_AXIS, _VOX_BLOCK, _VOX_COL, _VOX_ROW, _VOX_SPRITE


def _voxel_colour(record, origin, dx, dy, dz, view: float):
    """Surface colour (r, g, b) of voxel records, unfogged."""
    t = jnp.minimum(_unpack_t(record, view), view)
    block = _field(record, _VOX_BLOCK, 5)
    axis = _field(record, _VOX_AXIS, 2)
    px, py, pz = origin[0] + dx * t, origin[1] + dy * t, origin[2] + dz * t
    fx, fy, fz = px - jnp.floor(px), py - jnp.floor(py), pz - jnp.floor(pz)
    face = jnp.where(axis == 1, jnp.where(dy < 0, FACE_TOP, FACE_BOTTOM), FACE_SIDE)
    u = jnp.where(axis == 0, fz, fx)
    v = jnp.where(axis == 1, fz, 1.0 - fy)  # side faces: texel row 0 at the top
    r = jnp.clip(jnp.floor(v * TEX).astype(jnp.int32), 0, TEX - 1)
    c = jnp.clip(jnp.floor(u * TEX).astype(jnp.int32), 0, TEX - 1)
    texel = jnp.asarray(BLOCK_TEXTURE_RGB)[((block * 3 + face) * TEX + r) * TEX + c]
    sprite_texel = (block * SPRITE + _field(record, _VOX_ROW, 4)) * SPRITE + _field(record, _VOX_COL, 4)
    sprite = jnp.asarray(SPRITE_RGB_WORD)[sprite_texel]
    is_sprite = _field(record, _VOX_SPRITE, 1) == 1
    shade = jnp.where(axis == 0, SHADE_X, jnp.where(axis == 2, SHADE_Z, jnp.where(dy < 0, SHADE_TOP, SHADE_BOTTOM)))
    shade = jnp.where(is_sprite, 0.92, shade)
    return [c * shade for c in _unpack_rgb(jnp.where(is_sprite, sprite, texel))]


def _shade(vox, obj, obj_colour, cam: Camera, origin, underwater, view: float) -> chex.Array:
    """uint32[H, W]: r | g << 8 | b << 16 | class id << 24 of the nearer of the voxel and object hits, fogged."""
    dx, dy, dz = _rays(cam)
    t_vox = _unpack_t(vox, view)
    colour = _voxel_colour(vox, origin, dx, dy, dz, view)
    seg = jnp.where(jnp.isfinite(t_vox), jnp.asarray(BLOCK_CLASS)[_field(vox, _VOX_BLOCK, 5)], SKY_CLASS)
    t = t_vox
    if obj is not None:
        t_obj = _unpack_t(obj, view)
        obj_wins = t_obj < t_vox
        colour = [jnp.where(obj_wins, a, b) for a, b in zip(_unpack_rgb(obj_colour), colour)]
        seg = jnp.where(obj_wins, (obj_colour >> 24).astype(jnp.int32), seg)
        t = jnp.minimum(t_vox, t_obj)
    hit = jnp.isfinite(t)
    fog = jnp.clip((t - FOG_START * view) / ((1.0 - FOG_START) * view), 0.0, 1.0)
    fog = jnp.where(hit, fog * fog * (3.0 - 2.0 * fog), 1.0)
    sky_up = jnp.sqrt(jnp.clip(dy, 0.0, 1.0))
    water = jnp.clip(jnp.where(hit, t, UNDERWATER_FOG) / UNDERWATER_FOG, 0.0, 1.0)
    packed = seg.astype(jnp.uint32) << 24
    for ch in range(3):
        sky = SKY_HORIZON[ch] + (SKY_ZENITH[ch] - SKY_HORIZON[ch]) * sky_up
        c = colour[ch] * (1.0 - fog) + sky * fog
        c = jnp.where(underwater, c * (1.0 - water) * 0.6 + UNDERWATER[ch] * (0.4 + 0.6 * water), c)
        packed = packed | (jnp.clip(jnp.round(c * 255.0), 0, 255).astype(jnp.uint32) << (8 * ch))
    return packed
