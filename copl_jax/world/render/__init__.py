"""First-person renderer: RGB and per-pixel class ids (segmentation) of what the agent sees.

``render(state, params) -> (rgb uint8[H, W, 3], seg int32[H, W])`` is pure and jittable; vmap it over environments.
``render_view`` renders any eye and angles and also returns the depth.

Pipeline (docs/renderer.md has the reasons), one module per layer:

1. **Camera** (``camera``). A pinhole at the agent's eyes (feet + ``EYE_HEIGHT``) with Minecraft's yaw/pitch
   conventions.
2. **Voxels** (``voxels``). Each ray walks the (x, z) *columns* it crosses: a 2-D Amanatides-Woo DDA with a fixed
   step budget, in bands of image rows that stop once all their rays are done. A column is one ``uint32`` (worlds up
   to ``_PACKED_HEIGHT`` tall): bit y says "cell y is opaque" (water included), the top bits hold the column's
   plant. One gather and a few bit operations test the whole y-range the ray spans in the column, and the plant is
   a picture on a billboard through the cell's centre line that faces the ray, met at the closest approach.
3. **Objects** (``objects``). Animals are boxes in their own frame (rotated about y by the heading); dropped items
   are small cubes. The screen is cut into tiles, each keeping its ``_TILE_OBJECTS`` nearest objects whose
   projected bounding box touches it; each pixel slab-tests those objects' boxes only.
4. **Composite** (``shading``). The nearer of the voxel and the object hit wins per pixel (occlusion both ways);
   procedural textures, Minecraft's face light, fog toward the sky and a sky gradient give the colour, class ids
   give ``seg``.

``assets`` holds the host tables (textures, sprites, box models) built with NumPy at import; ``records`` the
per-pixel record codes the stages share. Everything runs in float32 with static shapes. XLA:CPU recomputes an
expensive elementwise producer inside every consumer, so each stage packs its result into one uint32 (or float32)
per pixel and is computed once behind a loop boundary (``_materialize``).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
from jax import lax

from copl_jax.world.blocks import BLOCK
from copl_jax.world.raycast import EYE_HEIGHT
from copl_jax.world.render.assets import _FAR_BOX  # noqa: F401  (the tests' marker of unused box slots)
from copl_jax.world.render.assets import (_OPAQUE_BITS, _WATER_BIT, BLOCK_CLASS, BLOCK_COLOUR,
                                          BLOCK_CROSS_PLANT, BLOCK_OPAQUE, BLOCK_TEXTURE, ITEM_COLOUR, ITEM_ROW,
                                          MAX_BOXES, MOB_CLASS, MOB_COLOUR, MOB_MODELS, MODEL_BOX_HI, MODEL_BOX_LO,
                                          MODEL_NAMES, PLANT_KIND, PLANT_NAMES, RENDER_OPAQUE, SHEARED_SHEEP_ROW,
                                          SPRITE, SPRITE_MASK, SPRITE_RGB, TEX, Box, BoxStyle, sprite_mask)
from copl_jax.world.render.camera import Camera, _rays, camera, camera_rays, project_points
from copl_jax.world.render.objects import _colour_objects, _gather_objects, _tiles, _trace_objects
from copl_jax.world.render.records import _materialize, _unpack_t
from copl_jax.world.render.shading import _shade
from copl_jax.world.render.voxels import _column_words, _resolve_hits, _trace_rows
from copl_jax.world.state import DropState, EnvParams, MobState, WorldState


class Frame(NamedTuple):
    rgb: chex.Array  # uint8[H, W, 3]
    seg: chex.Array  # int32[H, W], class ids (copl_jax.world.classes)
    depth: chex.Array  # float32[H, W], distance along the ray (inf: nothing within the view distance)


# A jit of its own: every program that draws frames (a trainer's step, an evaluation, the scene sampler) takes the
# traced renderer (~7,500 operations) from JAX's trace cache. inline=True splices it into the caller's jaxpr, so the
# compiled program is the one an unjitted renderer gives (a nested call left XLA a few different fusions).
@functools.partial(jax.jit, static_argnames=("image_height", "image_width", "vertical_fov", "view_distance"),
                   inline=True)
def render_view(
    blocks: chex.Array,
    mobs: MobState,
    drops: DropState,
    eye: chex.Array,
    yaw: chex.Array,
    pitch: chex.Array,
    *,
    image_height: int,
    image_width: int,
    vertical_fov: float = 70.0,
    view_distance: float = 24.0,
) -> Frame:
    """Render ``blocks`` uint8[X, Y, Z] with its mobs and drops from ``eye`` float[3] at (yaw, pitch) degrees."""
    size_x, size_y, size_z = blocks.shape
    view = float(view_distance)
    cam = camera(eye, yaw, pitch, image_height, image_width, vertical_fov)

    # Only columns within the view distance matter: crop them so the per-frame column words stay small.
    reach = int(math.ceil(view)) + 1
    crop_x, crop_z = min(size_x, 2 * reach), min(size_z, 2 * reach)
    start_x = jnp.clip(jnp.floor(cam.eye[0]).astype(jnp.int32) - reach, 0, size_x - crop_x)
    start_z = jnp.clip(jnp.floor(cam.eye[2]).astype(jnp.int32) - reach, 0, size_z - crop_z)
    crop = lax.dynamic_slice(blocks, (start_x, 0, start_z), (crop_x, size_y, crop_z))
    origin = cam.eye - jnp.stack([start_x, 0, start_z]).astype(jnp.float32)

    # With the eyes under water, water stops nothing and tints the view instead.
    ex, ey, ez = (jnp.floor(origin).astype(jnp.int32)[i] for i in range(3))
    inside = (ex >= 0) & (ex < crop_x) & (ey >= 0) & (ey < size_y) & (ez >= 0) & (ez < crop_z)
    eye_block = crop[jnp.clip(ex, 0, crop_x - 1), jnp.clip(ey, 0, size_y - 1), jnp.clip(ez, 0, crop_z - 1)]
    underwater = inside & (eye_block == BLOCK["water"])
    opaque_bits = jnp.where(underwater, jnp.uint32(_OPAQUE_BITS & ~_WATER_BIT), jnp.uint32(_OPAQUE_BITS))
    words = _column_words(crop, opaque_bits)

    steps = int(math.ceil(view * math.sqrt(2.0))) + 2  # columns a diagonal ray crosses within the view distance
    dx, dy, dz = _rays(cam, (-1,))
    hits = _trace_rows(words, origin, dx, dy, dz, view, size_y, steps, image_width)
    vox = _materialize(lambda: _resolve_hits(hits, crop, origin, dx, dy, dz, view), cam.eye[0],
                       (image_height * image_width,))
    vox = vox.reshape(image_height, image_width)

    objs = _gather_objects(mobs, drops)
    obj = obj_colour = None
    if objs.row.shape[0] > 0:
        tiles = _tiles(objs, cam, view)
        obj = _trace_objects(objs, cam, tiles, view)
        obj_colour = _materialize(lambda: _colour_objects(obj, objs, cam, tiles, view), cam.eye[0],
                                  (image_height, image_width))
    shaded = _materialize(lambda: _shade(vox, obj, obj_colour, cam, origin, underwater, view), cam.eye[0],
                          (image_height, image_width))
    rgb = jnp.stack([(shaded >> (8 * ch)) & jnp.uint32(0xFF) for ch in range(3)], axis=-1).astype(jnp.uint8)
    seg = (shaded >> 24).astype(jnp.int32)
    depth = _unpack_t(vox, view)
    if obj is not None:
        depth = jnp.minimum(depth, _unpack_t(obj, view))
    return Frame(rgb, seg, depth)


def render(state: WorldState, params: EnvParams) -> tuple[chex.Array, chex.Array]:
    """First-person view of the agent: (rgb uint8[H, W, 3], seg int32[H, W]) with H, W from ``params``."""
    if not isinstance(state, WorldState) or not isinstance(params, EnvParams):
        raise TypeError(f"render(state, params) takes a WorldState and an EnvParams; got {type(state).__name__} and "
                        f"{type(params).__name__}")
    if state.blocks.ndim != 3:  # static: checked once at trace time
        raise ValueError(f"render draws one world: state.blocks [X, Y, Z], got shape {tuple(state.blocks.shape)}; "
                         "accepted: one state (jax.vmap(render, in_axes=(0, None)) for a batch)")
    frame = render_view(
        state.blocks,
        state.mobs,
        state.drops,
        state.agent.pos + jnp.array([0.0, EYE_HEIGHT, 0.0], jnp.float32),
        state.agent.yaw,
        state.agent.pitch,
        image_height=params.image_height,
        image_width=params.image_width,
        vertical_fov=params.vertical_fov,
        view_distance=params.view_distance,
    )
    return frame.rgb, frame.seg


__all__ = [
    "BLOCK_CLASS", "BLOCK_COLOUR", "BLOCK_CROSS_PLANT", "BLOCK_OPAQUE", "BLOCK_TEXTURE", "Box", "BoxStyle", "Camera",
    "EYE_HEIGHT", "Frame", "ITEM_COLOUR", "ITEM_ROW", "MAX_BOXES", "MOB_CLASS", "MOB_COLOUR", "MOB_MODELS",
    "MODEL_BOX_HI", "MODEL_BOX_LO", "MODEL_NAMES", "PLANT_KIND", "PLANT_NAMES", "RENDER_OPAQUE", "SHEARED_SHEEP_ROW",
    "SPRITE", "SPRITE_MASK", "SPRITE_RGB", "TEX", "camera", "camera_rays", "project_points", "render", "render_view",
    "sprite_mask",
]
