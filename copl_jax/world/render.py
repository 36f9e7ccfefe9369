"""First-person renderer: RGB and per-pixel class ids (segmentation) of what the agent sees.

``render(state, params) -> (rgb uint8[H, W, 3], seg int32[H, W])`` is pure and jittable; vmap it over environments.
``render_view`` renders any eye and angles and also returns the depth.

Pipeline (docs/renderer.md has the reasons and the measurements):

1. **Camera.** A pinhole at the agent's eyes (feet + ``EYE_HEIGHT``) with Minecraft's yaw/pitch conventions.
2. **Voxels.** Each ray walks the (x, z) *columns* it crosses: a 2-D Amanatides-Woo DDA with a fixed step budget,
   in bands of image rows that stop once all their rays are done. A column is one ``uint32`` (worlds up to
   ``_PACKED_HEIGHT`` tall): bit y says "cell y is opaque" (water included), the top bits hold the column's plant.
   One gather and a few bit operations test the whole y-range the ray spans in the column, and the plant is a
   picture on a billboard through the cell's centre line that faces the ray, met at the closest approach.
3. **Objects.** Animals are boxes in their own frame (rotated about y by the heading); dropped items are small
   cubes. The screen is cut into tiles, each keeping its ``_TILE_OBJECTS`` nearest objects whose projected bounding
   box touches it; each pixel slab-tests those objects' boxes only.
4. **Composite.** The nearer of the voxel and the object hit wins per pixel (occlusion both ways); procedural
   textures, Minecraft's face light, fog toward the sky and a sky gradient give the colour, class ids give ``seg``.

Everything runs in float32 with static shapes. XLA:CPU recomputes an expensive elementwise producer inside every
consumer, so each stage packs its result into one uint32 (or float32) per pixel and is computed once behind a
loop boundary (``_materialize``).
"""

from __future__ import annotations

import math
import zlib
from typing import NamedTuple

import chex
import jax.numpy as jnp
import numpy as np
from jax import lax

from copl_jax.world import blocks as _blocks
from copl_jax.world import classes as _classes
from copl_jax.world import mob_types as _mob_types
from copl_jax.world.blocks import BLOCK, BLOCK_NAMES, ITEM_NAMES, NUM_BLOCKS, NUM_ITEMS
from copl_jax.world.classes import ITEM_CLASS, SKY_CLASS
from copl_jax.world.mob_types import MOB, MOB_NAMES, NUM_MOB_KINDS
from copl_jax.world.raycast import EYE_HEIGHT
from copl_jax.world.state import DropState, EnvParams, MobState, WorldState

# Host copies of the rule tables: the renderer's own tables are built from them with NumPy at import.
BLOCK_COLOUR = np.asarray(_blocks.BLOCK_COLOUR)
BLOCK_CROSS_PLANT = np.asarray(_blocks.BLOCK_CROSS_PLANT)
BLOCK_OPAQUE = np.asarray(_blocks.BLOCK_OPAQUE)
BLOCK_CLASS = np.asarray(_classes.BLOCK_CLASS)
MOB_CLASS = np.asarray(_classes.MOB_CLASS)
MOB_COLOUR = np.asarray(_mob_types.MOB_COLOUR)

# ----------------------------------------------------------------------------------------------------------------
# Tuning knobs (docs/renderer.md): cost grows with each, quality shortcuts shrink with each.
# ----------------------------------------------------------------------------------------------------------------
_UNROLL = 4  # DDA steps fused per loop iteration: XLA:CPU emits slow code for fusions with many gathers
_CHUNK_RAYS = 512  # rays per environment traced together: small enough to stay in cache, and a chunk stops as
_EARLY_EXIT = True  # soon as all its rays are done (rows looking at the ground finish after a few columns)
_TILE_OBJECTS = 3  # objects tested per screen tile; a fourth object overlapping the same tile is not drawn there
_NEAR = 0.05  # objects closer than this to the eye plane get a whole-screen bounding rectangle
_BIG = 1e30  # "never" for ray parameters of axis-parallel rays
_FAR_BOX = 1e4  # where unused box slots sit (beyond any view distance)

# ----------------------------------------------------------------------------------------------------------------
# Colours
# ----------------------------------------------------------------------------------------------------------------
SKY_ZENITH = np.array([118, 160, 250], np.float32) / 255.0
SKY_HORIZON = np.array([196, 218, 255], np.float32) / 255.0
UNDERWATER = np.array([28, 48, 150], np.float32) / 255.0
FOG_START = 0.5  # fog starts at this fraction of the view distance and is complete at the view distance
UNDERWATER_FOG = 10.0  # blocks to full fog with the eyes under water
# Minecraft's per-face light: top, bottom, faces along x, faces along z
SHADE_TOP, SHADE_BOTTOM, SHADE_X, SHADE_Z = 1.0, 0.5, 0.6, 0.8

RENDER_OPAQUE = BLOCK_OPAQUE.copy()
RENDER_OPAQUE[BLOCK["water"]] = True  # water is an opaque blue surface (unless the eyes are in it)
assert NUM_BLOCKS <= 32, "block-id bit sets are uint32"
_OPAQUE_BITS = int(sum(1 << b for b in range(NUM_BLOCKS) if RENDER_OPAQUE[b]))
_WATER_BIT = 1 << BLOCK["water"]


def _rng(tag: str) -> np.random.Generator:
    """A generator seeded by a name, so textures are identical in every process."""
    return np.random.default_rng(zlib.crc32(tag.encode()))


# ----------------------------------------------------------------------------------------------------------------
# Block textures: TEX x TEX texels per face, 3 face kinds (top, side, bottom), deterministic noise around the colour
# ----------------------------------------------------------------------------------------------------------------
TEX = 8
FACE_TOP, FACE_SIDE, FACE_BOTTOM = 0, 1, 2


def _noisy(colour, rng: np.random.Generator, amp: float, shape=(TEX, TEX)) -> np.ndarray:
    c = np.asarray(colour, np.float32) / 255.0
    n = rng.uniform(-1.0, 1.0, shape)[..., None]
    return np.clip(c * (1.0 + amp * n), 0.0, 1.0)


def _block_textures() -> np.ndarray:
    """float32[NUM_BLOCKS, 3, TEX, TEX, 3] in [0, 1]; row 0 of a side face is its top edge."""
    tex = np.zeros((NUM_BLOCKS, 3, TEX, TEX, 3), np.float32)
    for name, b in BLOCK.items():
        rng = _rng(name)
        base = BLOCK_COLOUR[b]
        faces = [_noisy(base, rng, 0.10) for _ in range(3)]
        if name == "grass":
            dirt = BLOCK_COLOUR[BLOCK["dirt"]]
            faces[FACE_TOP] = _noisy(base, rng, 0.16)
            side = _noisy(dirt, rng, 0.12)
            green = _noisy(base, rng, 0.16)
            drip = np.zeros((TEX, TEX), bool)
            drip[0] = True
            drip[1] = rng.uniform(size=TEX) < 0.7
            drip[2] = drip[1] & (rng.uniform(size=TEX) < 0.35)
            side[drip] = green[drip]
            faces[FACE_SIDE] = side
            faces[FACE_BOTTOM] = _noisy(dirt, rng, 0.12)
        elif name in ("dirt", "stone", "sand"):
            for f in faces:
                specks = rng.uniform(size=(TEX, TEX)) < (0.15 if name != "sand" else 0.08)
                f[specks] *= 0.78
        elif name == "water":
            for f in faces:
                rows = np.arange(TEX)[:, None] + 2 * np.sin(np.arange(TEX)[None, :] * 0.9)
                f[(np.round(rows).astype(int) % 4) == 0] *= 1.25
                np.clip(f, 0, 1, out=f)
        elif name == "log":
            bark = _noisy(base, rng, 0.08)
            bark[:, ::3] *= 0.72  # vertical bark furrows
            faces[FACE_SIDE] = bark
            ring = np.maximum(np.abs(np.arange(TEX) - 3.5)[:, None], np.abs(np.arange(TEX) - 3.5)[None, :])
            wood = _noisy((176, 140, 88), rng, 0.05)
            wood[np.floor(ring).astype(int) % 2 == 1] *= 0.82
            wood[ring > 3.0] = bark[ring > 3.0]
            faces[FACE_TOP] = wood
            faces[FACE_BOTTOM] = wood.copy()
        elif name == "leaves":
            for f in faces:
                f[:] = _noisy(base, rng, 0.22)
                holes = rng.uniform(size=(TEX, TEX)) < 0.22
                f[holes] *= 0.45
                light = rng.uniform(size=(TEX, TEX)) < 0.12
                f[light] = np.clip(f[light] * 1.35, 0, 1)
        elif name == "bedrock":
            for f in faces:
                light = rng.uniform(size=(TEX, TEX)) < 0.35
                f[light] = 0.38
        elif BLOCK_CROSS_PLANT[b]:
            faces = [np.broadcast_to(_sprite_mean(b), (TEX, TEX, 3)).copy() for _ in range(3)]
        tex[b] = np.stack(faces)
    return tex


# ----------------------------------------------------------------------------------------------------------------
# Plant sprites: a SPRITE x SPRITE cut-out picture on a vertical billboard through the cell's centre line that turns
# to face each ray, so one closest-approach test per column visit draws the plant (row 0 is the top of the cell).
# The silhouettes are formulas of the texel, evaluated the same way by the tracer (JAX) and the tables (NumPy).
# ----------------------------------------------------------------------------------------------------------------
SPRITE = 16
PLANT_NAMES = tuple(n for n in BLOCK_NAMES if BLOCK_CROSS_PLANT[BLOCK[n]])
PLANT_KIND = np.zeros(NUM_BLOCKS, np.int32)  # block id -> plant kind (0: not a plant)
for _k, _n in enumerate(PLANT_NAMES):
    PLANT_KIND[BLOCK[_n]] = _k + 1
assert len(PLANT_NAMES) <= 7, "plant kinds are 3 bits of a column word"
_GRASS_KIND, _MUSHROOM_KIND = PLANT_KIND[BLOCK["tall_grass"]], PLANT_KIND[BLOCK["red_mushroom"]]


def _grass_blades() -> list[int]:
    """Blade height per texel column of the tall-grass tuft (0: no blade)."""
    rng = _rng("tall_grass_sprite")
    return [int(rng.integers(5, 14)) if 0 < c < SPRITE - 1 and rng.uniform() < 0.75 else 0 for c in range(SPRITE)]


def _nibbles(values) -> tuple[int, int]:
    """16 values of 4 bits packed in two words (entries 0-7 and 8-15)."""
    return tuple(sum(int(v) << (4 * i) for i, v in enumerate(values[k : k + 8])) for k in (0, 8))


# Flowers and the mushroom are symmetric with one centred run of texels per row: store each row's half-width
# in half texels (texel c is drawn when |2c - 15| <= w; 0 = empty row). Tall grass is a blade height per column.
_FLOWER_ROWS = _nibbles([0, 1, 3, 5, 7, 7, 5, 3, 1, 1, 7, 5, 1, 1, 1, 1])  # petals, stem, a pair of leaves
_MUSHROOM_ROWS = _nibbles([0, 0, 0, 0, 0, 5, 7, 9, 9, 9, 3, 3, 3, 3, 3, 3])  # cap and stem
_GRASS_LO, _GRASS_HI = _nibbles(_grass_blades())


def sprite_mask(kind, r, c, xp=np):
    """Whether texel (row r, column c), both in [0, 16), of plant ``kind`` is drawn; integer arrays of NumPy (xp=np)
    or JAX (xp=jnp). The tracer evaluates this once per column visit, hence the packed nibble tables."""

    def nibble(words, i):
        word = xp.where(i < 8, xp.asarray(words[0], xp.uint32), xp.asarray(words[1], xp.uint32))
        return ((word >> (4 * (i & 7)).astype(xp.uint32)) & xp.asarray(15, xp.uint32)).astype(xp.int32)

    mushroom = kind == _MUSHROOM_KIND
    lo = xp.where(mushroom, xp.asarray(_MUSHROOM_ROWS[0], xp.uint32), xp.asarray(_FLOWER_ROWS[0], xp.uint32))
    hi = xp.where(mushroom, xp.asarray(_MUSHROOM_ROWS[1], xp.uint32), xp.asarray(_FLOWER_ROWS[1], xp.uint32))
    row_run = xp.abs(2 * c - 15) <= nibble((lo, hi), r)
    grass = r >= SPRITE - nibble((_GRASS_LO, _GRASS_HI), c)
    return (kind > 0) & xp.where(kind == _GRASS_KIND, grass, row_run)


def _plant_sprites() -> tuple[np.ndarray, np.ndarray]:
    """bool[NUM_BLOCKS, SPRITE, SPRITE] cut-out masks and float32[NUM_BLOCKS, SPRITE, SPRITE, 3] colours."""
    rr, cc = np.mgrid[0:SPRITE, 0:SPRITE]
    masks = np.stack([sprite_mask(np.full_like(rr, PLANT_KIND[b]), rr, cc) for b in range(NUM_BLOCKS)])
    rgbs = np.zeros((NUM_BLOCKS, SPRITE, SPRITE, 3), np.float32)
    stem = np.asarray((45, 115, 35), np.float32) / 255
    head = (np.abs(2 * rr - 9) + np.abs(2 * cc - 15)) <= 8
    rim = head & ((np.abs(2 * rr - 9) + np.abs(2 * cc - 15)) >= 7)
    mid = (np.abs(rr - 4.5) <= 1) & (np.abs(cc - 7.5) <= 1)
    leaves = ((rr == 10) & (np.abs(2 * cc - 15) <= 7)) | ((rr == 11) & (np.abs(2 * cc - 15) <= 5))
    for name in PLANT_NAMES:
        b = BLOCK[name]
        rng = _rng(name + "_sprite")
        colour = np.asarray(BLOCK_COLOUR[b], np.float32) / 255
        if b == BLOCK["tall_grass"]:
            rgb = _noisy(BLOCK_COLOUR[b], rng, 0.25, (SPRITE, SPRITE))
        elif b == BLOCK["red_mushroom"]:
            rgb = np.broadcast_to(np.asarray((225, 215, 195), np.float32) / 255, (SPRITE, SPRITE, 3)).copy()
            rgb[rr < 10] = colour
            for r, c in ((6, 6), (7, 10), (8, 4), (8, 8), (6, 9)):  # white dots on the cap
                rgb[r, c] = 0.95
        else:  # a flower: green stem and leaves, petals with a darker rim, a yellow (orange) centre
            rgb = np.broadcast_to(stem, (SPRITE, SPRITE, 3)).copy()
            rgb[leaves] *= 1.15
            rgb[head] = colour
            rgb[rim] *= 0.8
            centre = (230, 140, 30) if b == BLOCK["yellow_flower"] else (250, 215, 40)
            rgb[mid] = np.asarray(centre, np.float32) / 255
        rgbs[b] = np.where(masks[b][..., None], rgb, 0.0)
    return masks, rgbs


def _sprite_mean(b: int) -> np.ndarray:
    m, rgb = SPRITE_MASK[b], SPRITE_RGB[b]
    return rgb[m].mean(axis=0) if m.any() else BLOCK_COLOUR[b] / 255.0


SPRITE_MASK, SPRITE_RGB = _plant_sprites()
BLOCK_TEXTURE = _block_textures()

# ----------------------------------------------------------------------------------------------------------------
# Box models. Local frame of an animal: a = its left, y = up, b = forward (its heading); origin at the feet centre.
# ----------------------------------------------------------------------------------------------------------------
PATTERN_PLAIN, PATTERN_SPOTS, PATTERN_FACE, PATTERN_ITEM = 0, 1, 2, 3


class BoxStyle(NamedTuple):
    colour: tuple[int, int, int]
    second: tuple[int, int, int] = (0, 0, 0)  # spots, or eyes of a face
    pattern: int = PATTERN_PLAIN
    noise: float = 0.08  # texel brightness jitter
    spots: float = 0.35  # fraction of the spot lattice in the second colour (PATTERN_SPOTS)


class Box(NamedTuple):
    centre: tuple[float, float, float]  # (a, y, b)
    size: tuple[float, float, float]
    style: BoxStyle


def _legs(da: float, db: float, size: tuple[float, float, float], style: BoxStyle) -> list[Box]:
    """Four legs standing on the ground at (+-da, +-db)."""
    return [Box((sa * da, size[1] / 2, sb * db), size, style) for sa in (1, -1) for sb in (1, -1)]


def _cow_like(body: BoxStyle, legs: BoxStyle, head: BoxStyle) -> list[Box]:
    return [
        Box((0.0, 0.98, -0.05), (0.72, 0.56, 0.95), body),
        Box((0.0, 1.16, 0.60), (0.46, 0.44, 0.34), head),
        Box((0.0, 1.03, 0.80), (0.28, 0.18, 0.07), BoxStyle((205, 190, 172))),  # muzzle
        Box((0.0, 1.40, 0.62), (0.66, 0.07, 0.07), BoxStyle((218, 212, 196))),  # horns: one bar through the head
        *_legs(0.2, 0.3, (0.2, 0.7, 0.2), legs),
    ]


def _mob_models() -> dict[str, list[Box]]:
    white = (235, 235, 230)
    cow = BoxStyle(tuple(MOB_COLOUR[MOB["cow"]]), white, PATTERN_SPOTS)
    cow_head = BoxStyle(tuple(MOB_COLOUR[MOB["cow"]]), (15, 15, 15), PATTERN_FACE)
    red = tuple(MOB_COLOUR[MOB["mushroom_cow"]])
    moo = BoxStyle(red, (222, 214, 204), PATTERN_SPOTS, spots=0.2)
    moo_head = BoxStyle(red, (15, 15, 15), PATTERN_FACE)
    cap = BoxStyle((212, 30, 30), (245, 245, 245), PATTERN_SPOTS, 0.05, spots=0.3)
    stem = BoxStyle((232, 224, 204))
    wool = BoxStyle(tuple(MOB_COLOUR[MOB["sheep"]]), noise=0.14)
    sheep_face = BoxStyle((214, 184, 160), (20, 20, 20), PATTERN_FACE)
    sheep_skin = BoxStyle((214, 184, 160))
    pink = tuple(MOB_COLOUR[MOB["pig"]])
    chick = tuple(MOB_COLOUR[MOB["chicken"]])
    spider = tuple(MOB_COLOUR[MOB["spider"]])
    llama = tuple(MOB_COLOUR[MOB["llama"]])
    horse = tuple(MOB_COLOUR[MOB["horse"]])
    mane = BoxStyle((58, 38, 24))
    sheep_head = [
        Box((0.0, 1.05, 0.60), (0.38, 0.38, 0.32), sheep_face),
        *_legs(0.2, 0.3, (0.18, 0.6, 0.18), sheep_skin),
    ]
    return {
        "cow": _cow_like(cow, cow, cow_head) + [Box((0.0, 0.66, -0.15), (0.2, 0.08, 0.2), BoxStyle((232, 160, 165)))],
        "mushroom_cow": _cow_like(moo, moo, moo_head)
        + [
            Box((0.15, 1.34, -0.28), (0.09, 0.16, 0.09), stem),
            Box((0.15, 1.46, -0.28), (0.32, 0.12, 0.32), cap),
            Box((-0.13, 1.34, 0.14), (0.09, 0.16, 0.09), stem),
            Box((-0.13, 1.46, 0.14), (0.32, 0.12, 0.32), cap),
        ],
        "sheep": [
            Box((0.0, 0.85, -0.05), (0.80, 0.62, 1.00), wool),
            Box((0.0, 1.22, 0.55), (0.44, 0.16, 0.26), wool),  # wool cap on the head
            *sheep_head,
        ],
        "sheep_sheared": [Box((0.0, 0.84, -0.05), (0.54, 0.44, 0.86), BoxStyle((226, 170, 156))), *sheep_head],
        "pig": [
            Box((0.0, 0.60, -0.05), (0.62, 0.50, 0.92), BoxStyle(pink)),
            Box((0.0, 0.70, 0.58), (0.50, 0.48, 0.42), BoxStyle(pink, (20, 20, 20), PATTERN_FACE)),
            Box((0.0, 0.60, 0.82), (0.26, 0.18, 0.07), BoxStyle((222, 122, 128))),  # snout
            *_legs(0.17, 0.28, (0.22, 0.36, 0.22), BoxStyle(pink)),
        ],
        "chicken": [
            Box((0.0, 0.42, -0.02), (0.30, 0.28, 0.38), BoxStyle(chick, noise=0.04)),
            Box((0.0, 0.60, 0.17), (0.20, 0.28, 0.16), BoxStyle(chick, (20, 20, 20), PATTERN_FACE, 0.04)),
            Box((0.0, 0.61, 0.29), (0.20, 0.08, 0.09), BoxStyle((240, 170, 40))),  # beak
            Box((0.0, 0.52, 0.27), (0.10, 0.10, 0.06), BoxStyle((210, 30, 30))),  # wattle
            Box((0.17, 0.45, -0.02), (0.04, 0.20, 0.30), BoxStyle((228, 228, 228))),
            Box((-0.17, 0.45, -0.02), (0.04, 0.20, 0.30), BoxStyle((228, 228, 228))),
            Box((0.07, 0.14, 0.0), (0.05, 0.28, 0.05), BoxStyle((230, 160, 40))),
            Box((-0.07, 0.14, 0.0), (0.05, 0.28, 0.05), BoxStyle((230, 160, 40))),
        ],
        "spider": [
            Box((0.0, 0.55, -0.38), (0.72, 0.55, 0.76), BoxStyle(spider, (95, 30, 25), PATTERN_SPOTS, 0.1)),
            Box((0.0, 0.50, 0.06), (0.42, 0.36, 0.36), BoxStyle(spider)),
            Box((0.0, 0.52, 0.40), (0.50, 0.44, 0.36), BoxStyle((58, 48, 40), (210, 20, 20), PATTERN_FACE)),
            # legs: four bars through the body, the outer ends resting on feet
            *[Box((0.0, 0.56, b), (1.34, 0.07, 0.07), BoxStyle((40, 34, 28))) for b in (-0.22, -0.06, 0.10, 0.26)],
            *[Box((sa * 0.635, 0.28, b), (0.07, 0.56, 0.07), BoxStyle((40, 34, 28)))
              for sa in (1, -1) for b in (-0.22, 0.26)],
        ],
        "llama": [
            Box((0.0, 1.00, -0.10), (0.60, 0.55, 0.95), BoxStyle(llama, noise=0.12)),
            Box((0.0, 1.40, 0.30), (0.30, 0.75, 0.30), BoxStyle(llama, noise=0.12)),  # neck
            Box((0.0, 1.68, 0.43), (0.36, 0.30, 0.36), BoxStyle(llama, (25, 25, 25), PATTERN_FACE)),
            Box((0.0, 1.60, 0.66), (0.22, 0.16, 0.14), BoxStyle((186, 160, 116))),  # snout
            Box((0.11, 1.88, 0.35), (0.07, 0.12, 0.06), BoxStyle((176, 154, 110))),  # ears
            Box((-0.11, 1.88, 0.35), (0.07, 0.12, 0.06), BoxStyle((176, 154, 110))),
            *_legs(0.18, 0.3, (0.2, 0.76, 0.2), BoxStyle(llama, noise=0.12)),
        ],
        "horse": [
            Box((0.0, 1.05, -0.10), (0.60, 0.55, 1.15), BoxStyle(horse, noise=0.05)),
            Box((0.0, 1.35, 0.50), (0.28, 0.50, 0.40), BoxStyle(horse, noise=0.05)),  # neck
            Box((0.0, 1.45, 0.80), (0.28, 0.28, 0.50), BoxStyle(horse, (20, 14, 10), PATTERN_FACE, 0.05)),  # long head
            Box((0.0, 1.45, 0.42), (0.10, 0.40, 0.32), mane),
            Box((0.0, 1.00, -0.74), (0.14, 0.55, 0.12), mane),  # tail
            Box((0.08, 1.65, 0.62), (0.06, 0.12, 0.06), BoxStyle(horse)),  # ears
            Box((-0.08, 1.65, 0.62), (0.06, 0.12, 0.06), BoxStyle(horse)),
            *_legs(0.18, 0.42, (0.18, 0.8, 0.18), BoxStyle((122, 78, 44), noise=0.05)),
        ],
        "item": [Box((0.0, 0.0, 0.0), (0.25, 0.25, 0.25), BoxStyle((255, 255, 255), pattern=PATTERN_ITEM, noise=0.1))],
    }


MOB_MODELS = _mob_models()
# Rows of the box tables: one per mob kind, then the sheared sheep, then the dropped item.
MODEL_NAMES = (*MOB_NAMES, "sheep_sheared", "item")
SHEARED_SHEEP_ROW = len(MOB_NAMES)
ITEM_ROW = len(MOB_NAMES) + 1
MAX_BOXES = max(len(MOB_MODELS[n]) for n in MODEL_NAMES)


def _box_tables():
    styles: list[BoxStyle] = []
    lo = np.full((len(MODEL_NAMES), MAX_BOXES, 3), _FAR_BOX, np.float32)
    hi = np.full((len(MODEL_NAMES), MAX_BOXES, 3), _FAR_BOX, np.float32)
    style = np.zeros((len(MODEL_NAMES), MAX_BOXES), np.int32)
    for r, name in enumerate(MODEL_NAMES):
        for j, box in enumerate(MOB_MODELS[name]):
            c, s = np.asarray(box.centre, np.float32), np.asarray(box.size, np.float32)
            lo[r, j], hi[r, j] = c - s / 2, c + s / 2
            if box.style not in styles:
                styles.append(box.style)
            style[r, j] = styles.index(box.style)
    used = lo < _FAR_BOX / 2
    bounds_lo = np.where(used, lo, np.inf).min(axis=1)
    bounds_hi = np.where(used, hi, -np.inf).max(axis=1)
    style_colour = np.array([s.colour for s in styles], np.float32) / 255
    style_second = np.array([s.second for s in styles], np.float32) / 255
    style_pattern = np.array([s.pattern for s in styles], np.int32)
    style_noise = np.array([s.noise for s in styles], np.float32)
    style_spots = np.array([s.spots for s in styles], np.float32)
    return lo, hi, style, bounds_lo, bounds_hi, style_colour, style_second, style_pattern, style_noise, style_spots


(
    MODEL_BOX_LO,  # float32[rows, MAX_BOXES, 3], local (a, y, b); unused slots far away
    MODEL_BOX_HI,
    MODEL_BOX_STYLE,  # int32[rows, MAX_BOXES]
    MODEL_BOUNDS_LO,  # float32[rows, 3]: union of the boxes
    MODEL_BOUNDS_HI,
    STYLE_COLOUR,  # float32[styles, 3]
    STYLE_SECOND,
    STYLE_PATTERN,  # int32[styles]
    STYLE_NOISE,  # float32[styles]
    STYLE_SPOTS,  # float32[styles]
) = _box_tables()


def _item_colours() -> np.ndarray:
    """float32[NUM_ITEMS, 3]: the colour of a dropped item's cube."""
    named = {
        "none": (128, 128, 128),
        "diamond_sword": (90, 225, 220),
        "bucket": (190, 190, 200),
        "shears": (170, 170, 170),
        "golden_axe": (240, 200, 60),
        "diamond_shovel": (90, 225, 220),
        "milk_bucket": (245, 245, 245),
        "water_bucket": (60, 90, 230),
        "wool": (240, 240, 240),
        "mushroom": tuple(BLOCK_COLOUR[BLOCK["red_mushroom"]]),
        "leaves": tuple(BLOCK_COLOUR[BLOCK["leaves"]]),
        "cobblestone": (110, 110, 110),
    }
    out = np.zeros((NUM_ITEMS, 3), np.float32)
    for i, name in enumerate(ITEM_NAMES):
        colour = named.get(name, BLOCK_COLOUR[BLOCK[name]] if name in BLOCK else (128, 128, 128))
        out[i] = np.asarray(colour, np.float32) / 255
    return out


ITEM_COLOUR = _item_colours()


def _rgb_words(rgb: np.ndarray) -> np.ndarray:
    """uint32 r | g << 8 | b << 16 of colours float[..., 3] in [0, 1]."""
    q = np.clip(np.round(np.asarray(rgb) * 255), 0, 255).astype(np.uint32)
    return q[..., 0] | (q[..., 1] << 8) | (q[..., 2] << 16)


# Shading inputs of every model box packed in two words, so the colouring stage selects words instead of gathering
# values: LOOK = colour | pattern << 24 | spot fraction in 16ths << 26 | texel noise in 0.04 steps << 30.
_LOOK_PATTERN, _LOOK_SPOTS, _LOOK_NOISE = 24, 26, 30


def _look_words(colour, pattern, spots, noise) -> np.ndarray:
    spots_q = np.clip(np.round(np.asarray(spots) * 16), 0, 15).astype(np.uint32)
    noise_q = np.clip(np.round(np.asarray(noise) / 0.04), 0, 3).astype(np.uint32)
    return _rgb_words(colour) | (np.asarray(pattern, np.uint32) << 24) | (spots_q << 26) | (noise_q << 30)


BOX_LOOK = _look_words(STYLE_COLOUR[MODEL_BOX_STYLE], STYLE_PATTERN[MODEL_BOX_STYLE], STYLE_SPOTS[MODEL_BOX_STYLE],
                       STYLE_NOISE[MODEL_BOX_STYLE])  # uint32[rows, MAX_BOXES]
BOX_SECOND = _rgb_words(STYLE_SECOND[MODEL_BOX_STYLE])  # uint32[rows, MAX_BOXES]
ITEM_LOOK = _look_words(ITEM_COLOUR, np.full(NUM_ITEMS, PATTERN_PLAIN), np.zeros(NUM_ITEMS), np.full(NUM_ITEMS, 0.08))
BLOCK_TEXTURE_RGB = _rgb_words(BLOCK_TEXTURE).reshape(-1)  # uint32[block, face, row, col] flattened
SPRITE_RGB_WORD = _rgb_words(SPRITE_RGB).reshape(-1)  # uint32[block, row, col] flattened

# ----------------------------------------------------------------------------------------------------------------
# Camera
# ----------------------------------------------------------------------------------------------------------------


class Camera(NamedTuple):
    eye: chex.Array  # float32[3]
    forward: chex.Array  # float32[3]
    right: chex.Array  # float32[3]
    up: chex.Array  # float32[3]
    tan_half_v: float  # tan(vertical_fov / 2)
    aspect: float  # width / height
    height: int
    width: int


def camera(eye, yaw, pitch, image_height: int, image_width: int, vertical_fov: float) -> Camera:
    """Pinhole camera at ``eye`` (float[3]) looking along Minecraft's (yaw, pitch) in degrees."""
    y, p = jnp.deg2rad(jnp.asarray(yaw, jnp.float32)), jnp.deg2rad(jnp.asarray(pitch, jnp.float32))
    forward = jnp.stack([-jnp.sin(y) * jnp.cos(p), -jnp.sin(p), jnp.cos(y) * jnp.cos(p)])
    right = jnp.stack([-jnp.cos(y), jnp.zeros_like(y), -jnp.sin(y)])
    up = jnp.cross(right, forward)
    return Camera(
        jnp.asarray(eye, jnp.float32),
        forward,
        right,
        up,
        math.tan(math.radians(vertical_fov) / 2),
        image_width / image_height,
        image_height,
        image_width,
    )


def camera_rays(cam: Camera) -> chex.Array:
    """float32[H, W, 3] unit ray directions through the pixel centres (row 0 at the top, column 0 at the left)."""
    v = (1.0 - 2.0 * (np.arange(cam.height, dtype=np.float32) + 0.5) / cam.height) * cam.tan_half_v
    u = (2.0 * (np.arange(cam.width, dtype=np.float32) + 0.5) / cam.width - 1.0) * cam.tan_half_v * cam.aspect
    d = cam.forward + u[None, :, None] * cam.right + v[:, None, None] * cam.up
    return d * lax.rsqrt(jnp.sum(d * d, axis=-1, keepdims=True))


def project_points(cam: Camera, points: chex.Array) -> tuple[chex.Array, chex.Array, chex.Array]:
    """Continuous pixel coordinates of world points float[..., 3]: (row, col, depth along the view axis).

    Pixel (i, j) has its centre at (row, col) = (i, j); points behind the eye get depth <= 0 and meaningless rows.
    """
    rel = points - cam.eye
    depth = rel @ cam.forward
    z = jnp.where(jnp.abs(depth) < 1e-6, 1e-6, depth)
    col = ((rel @ cam.right) / z / (cam.tan_half_v * cam.aspect) + 1.0) * cam.width / 2 - 0.5
    row = (1.0 - (rel @ cam.up) / z / cam.tan_half_v) * cam.height / 2 - 0.5
    return row, col, depth


# ----------------------------------------------------------------------------------------------------------------
# Stage plumbing. XLA:CPU fuses an expensive elementwise producer into *each* of its consumers and recomputes it
# there (a 24-box test read by 4 consumers ran 55x slower than computed once). So every stage below computes one
# bit-packed uint32 per pixel, inside a loop whose trip count XLA cannot infer: a fusion boundary it keeps.
# ----------------------------------------------------------------------------------------------------------------


def _materialize(fn, token: chex.Array, shape: tuple[int, ...]):
    """``fn()``, a uint32 array of ``shape``, computed exactly once into a buffer. ``token`` is any finite traced
    float (the trip count is 1). The caller states the shape: finding it with ``jax.eval_shape(fn)`` traced every
    stage twice (~1.5 s of each cold start; ``lax.optimization_barrier`` instead of the loop is no fusion boundary
    here: the renderer ran 3.4x slower)."""
    init = jnp.zeros(shape, jnp.uint32)
    trips = 1 + (token > jnp.float32(3e38)).astype(jnp.int32)
    return lax.fori_loop(0, trips, lambda _, __: fn(), init)


_T_NONE = 0xFFFF  # 16-bit distance code for "nothing within the view distance"


def _pack_t(t: chex.Array, view: float) -> chex.Array:
    """Distance in [0, view] -> 16-bit code (resolution view / 65534, ~4e-4 blocks at 24); beyond -> _T_NONE."""
    q = jnp.clip(jnp.round(t * ((_T_NONE - 1) / view)), 0, _T_NONE - 1).astype(jnp.uint32)
    return jnp.where(t <= view, q, jnp.uint32(_T_NONE))


def _unpack_t(code: chex.Array, view: float) -> chex.Array:
    q = code & jnp.uint32(0xFFFF)
    return jnp.where(q == _T_NONE, jnp.inf, q.astype(jnp.float32) * (view / (_T_NONE - 1)))


def _field(code: chex.Array, shift: int, bits: int) -> chex.Array:
    return ((code >> shift) & jnp.uint32((1 << bits) - 1)).astype(jnp.int32)


def _safe_inv(x: chex.Array) -> chex.Array:
    return 1.0 / jnp.where(jnp.abs(x) < 1e-7, jnp.where(x < 0, -1e-7, 1e-7), x)


def _rays(cam: Camera, shape=None):
    """Unit ray directions as three float32[H, W] arrays (reshaped to ``shape`` if given)."""
    d = camera_rays(cam)
    comps = (d[..., 0], d[..., 1], d[..., 2])
    return comps if shape is None else tuple(c.reshape(shape) for c in comps)


# ----------------------------------------------------------------------------------------------------------------
# Voxel pass
# ----------------------------------------------------------------------------------------------------------------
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


# ----------------------------------------------------------------------------------------------------------------
# Object pass (mobs and dropped items), in screen tiles
# ----------------------------------------------------------------------------------------------------------------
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
    columns (tiles 6 pixels wide ran the object pass 2.3x slower than 8, and 8 is half an AVX-512 register)."""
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


def _unpack_rgb(word: chex.Array):
    return [((word >> (8 * ch)) & jnp.uint32(255)).astype(jnp.float32) * (1.0 / 255.0) for ch in range(3)]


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


# ----------------------------------------------------------------------------------------------------------------
# Shading
# ----------------------------------------------------------------------------------------------------------------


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


# ----------------------------------------------------------------------------------------------------------------
# Entry points
# ----------------------------------------------------------------------------------------------------------------


class Frame(NamedTuple):
    rgb: chex.Array  # uint8[H, W, 3]
    seg: chex.Array  # int32[H, W], class ids (copl_jax.world.classes)
    depth: chex.Array  # float32[H, W], distance along the ray (inf: nothing within the view distance)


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
