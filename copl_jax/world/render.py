"""First-person renderer: RGB and per-pixel class ids (segmentation) of what the agent sees.

``render(state, params) -> (rgb uint8[H, W, 3], seg int32[H, W])`` is pure and jittable; vmap it over environments.

Pipeline (docs/renderer.md has the reasons and the measurements):

1. **Camera.** A pinhole at the agent's eyes (feet + ``EYE_HEIGHT``) with Minecraft's yaw/pitch conventions.
2. **Voxels.** Every ray walks the (x, z) *columns* it crosses (a 2-D Amanatides-Woo DDA with a fixed step count). A
   column is one ``uint32`` whose bit ``y`` says "this cell stops rays" (opaque blocks, water, plants), so one
   visit tests the whole y-range the ray spans inside that column with bit arithmetic and one gather; that is what
   makes the pass cheap on a CPU, where gathers dominate. The first ``_STOPS`` stops of each ray are recorded and
   resolved afterwards: an opaque cell ends the ray, a plant cell ends it only where its cross sprite is opaque.
3. **Objects.** Mobs are sets of boxes in the animal's own frame (rotated about y by its heading); dropped items are
   small cubes. The screen is cut into tiles, each tile keeps the ``_TILE_OBJECTS`` nearest objects whose projected
   bounding box touches it, and each pixel slab-tests the boxes of its tile's objects only.
4. **Composite.** The nearer of voxel and object hit wins per pixel (occlusion both ways); textures, face shading,
   fog toward the sky colour and a sky gradient give the colour; the class ids give ``seg``.

Worlds up to 32 blocks tall take the fast path (one word per column); taller worlds use two words per visit.
"""

from __future__ import annotations

import math
import zlib
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from copl_jax.world import blocks as _blocks
from copl_jax.world import classes as _classes
from copl_jax.world import mob_types as _mob_types
from copl_jax.world.blocks import BLOCK, ITEM_NAMES, NUM_BLOCKS, NUM_ITEMS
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
_STOPS = 3  # cells recorded per ray; a ray passing more plant cells than this (missing their sprites) ends there
_UNROLL = 4  # DDA steps fused per loop iteration: XLA:CPU emits slow code for fusions with many gathers
_ROW_CHUNK = 0  # image rows traced together (0: all); smaller chunks keep the DDA state in cache
_EARLY_EXIT = False  # stop a chunk's DDA once all its rays are done
_TILE_OBJECTS = 2  # objects tested per screen tile; a third object overlapping the same tile is not drawn there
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
_STOP = RENDER_OPAQUE | BLOCK_CROSS_PLANT
assert NUM_BLOCKS <= 32, "block-id bit sets are uint32"
_STOP_BITS = int(sum(1 << b for b in range(NUM_BLOCKS) if _STOP[b]))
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
            for i, f in enumerate(faces):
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
# Plant sprites: two crossed vertical quads per plant cell (as Minecraft draws them), SPRITE x SPRITE texels with a
# cut-out mask. Row 0 is the top of the cell.
# ----------------------------------------------------------------------------------------------------------------
SPRITE = 16
_STEM = (45, 115, 35)


def _flower(petal, centre) -> tuple[np.ndarray, np.ndarray]:
    mask = np.zeros((SPRITE, SPRITE), bool)
    rgb = np.zeros((SPRITE, SPRITE, 3), np.float32)
    stem = np.asarray(_STEM, np.float32) / 255
    mask[7:16, 7:9] = True
    rgb[7:16, 7:9] = stem
    for r, c0, c1 in ((11, 4, 7), (12, 5, 7), (10, 9, 12), (11, 9, 11)):  # two leaves
        mask[r, c0:c1] = True
        rgb[r, c0:c1] = stem * 1.1
    rr, cc = np.mgrid[0:SPRITE, 0:SPRITE]
    head = (np.abs(rr - 4.5) + np.abs(cc - 7.5)) <= 4.0
    mask |= head
    rgb[head] = np.asarray(petal, np.float32) / 255
    rgb[head & (np.abs(rr - 4.5) + np.abs(cc - 7.5) >= 3.5)] *= 0.8  # darker rim
    mid = (np.abs(rr - 4.5) <= 1) & (np.abs(cc - 7.5) <= 1)
    rgb[mid] = np.asarray(centre, np.float32) / 255
    return mask, rgb


def _plant_sprites() -> tuple[np.ndarray, np.ndarray]:
    """bool[NUM_BLOCKS, SPRITE, SPRITE] cut-out masks and float32[NUM_BLOCKS, SPRITE, SPRITE, 3] colours."""
    masks = np.zeros((NUM_BLOCKS, SPRITE, SPRITE), bool)
    rgbs = np.zeros((NUM_BLOCKS, SPRITE, SPRITE, 3), np.float32)
    yellow, orange = (250, 215, 40), (230, 140, 30)
    for name in ("red_flower", "blue_flower", "white_flower", "yellow_flower"):
        b = BLOCK[name]
        masks[b], rgbs[b] = _flower(BLOCK_COLOUR[b], orange if name == "yellow_flower" else yellow)
    # tall grass: a tuft of blades of random height
    b = BLOCK["tall_grass"]
    rng = _rng("tall_grass_sprite")
    for c in range(1, SPRITE - 1):
        if rng.uniform() < 0.75:
            h = int(rng.integers(5, 14))
            masks[b, SPRITE - h :, c] = True
            rgbs[b, SPRITE - h :, c] = _noisy(BLOCK_COLOUR[b], rng, 0.25, (h,))
    # red mushroom: pale stem and a red cap with white dots
    b = BLOCK["red_mushroom"]
    stem = np.asarray((225, 215, 195), np.float32) / 255
    masks[b, 10:16, 6:10] = True
    rgbs[b, 10:16, 6:10] = stem
    for r, c0, c1 in ((5, 5, 11), (6, 4, 12), (7, 3, 13), (8, 3, 13), (9, 3, 13)):
        masks[b, r, c0:c1] = True
        rgbs[b, r, c0:c1] = np.asarray(BLOCK_COLOUR[b], np.float32) / 255
    for r, c in ((6, 6), (7, 10), (8, 4), (8, 8), (6, 9)):
        rgbs[b, r, c] = 0.95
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


def _legs(dx: float, dz: float, size: tuple[float, float, float], style: BoxStyle, dz_back: float | None = None):
    back = dz if dz_back is None else dz_back
    h = size[1] / 2
    return [Box((sa * dx, h, sb), size, style) for sa in (1, -1) for sb in (dz, -back)]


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
            Box((0.16, 1.32, -0.28), (0.08, 0.12, 0.08), stem),
            Box((0.16, 1.42, -0.28), (0.28, 0.10, 0.28), cap),
            Box((-0.14, 1.32, 0.12), (0.08, 0.12, 0.08), stem),
            Box((-0.14, 1.42, 0.12), (0.28, 0.10, 0.28), cap),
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
            *[Box((sa * 0.635, 0.28, b), (0.07, 0.56, 0.07), BoxStyle((40, 34, 28))) for sa in (1, -1) for b in (-0.22, 0.26)],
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


def _materialize(fn, token: chex.Array):
    """``fn()`` computed exactly once into a buffer. ``token`` is any finite traced float (the trip count is 1)."""
    shape = jax.eval_shape(fn)
    init = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shape)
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
# voxel record: t (16 bits) | block (5) | face axis (2) | sprite (1) | sprite texel row (4) | column (4)
_VOX_BLOCK, _VOX_AXIS, _VOX_SPRITE, _VOX_ROW, _VOX_COL = 16, 21, 23, 24, 28
assert NUM_BLOCKS <= 32 and SPRITE == 16


def _column_words(crop: chex.Array, stop_bits: chex.Array) -> chex.Array:
    """uint32[W, Cx, Cz]: bit (y % 32) of word y // 32 is set where cell (x, y, z) stops rays."""
    size_y = crop.shape[1]
    stops = (stop_bits >> crop.astype(jnp.uint32)) & jnp.uint32(1)  # [Cx, Y, Cz]
    words = []
    for w in range((size_y + 31) // 32):
        part = stops[:, 32 * w : 32 * (w + 1)]
        shifts = jnp.arange(part.shape[1], dtype=jnp.uint32)[None, :, None]
        words.append(jnp.sum(part << shifts, axis=1, dtype=jnp.uint32))
    return jnp.stack(words)


def _first_bit(h: chex.Array, descending: chex.Array) -> chex.Array:
    """Index of the highest (descending rays) or lowest set bit of uint32 ``h`` (garbage when h == 0)."""
    top = 31 - lax.clz(h).astype(jnp.int32)
    low = 31 - lax.clz(h & (~h + jnp.uint32(1))).astype(jnp.int32)
    return jnp.where(descending, top, low)


def _bit_range(lo: chex.Array, hi: chex.Array) -> chex.Array:
    """uint32 with bits lo..hi set, for 0 <= lo <= hi <= 31."""
    full = jnp.uint32(0xFFFFFFFF)
    return (full >> (31 - hi).astype(jnp.uint32)) & (full << lo.astype(jnp.uint32))


def _trace_columns(words, origin, dx, dy, dz, view: float, size_y: int, steps: int):
    """The first ``_STOPS`` stop cells along each ray, in ray order (2-D DDA over columns, ``steps`` columns).

    words: uint32[W, Cx, Cz]; origin: float32[3] in crop coordinates; dx, dy, dz: float32[R] unit directions.
    Returns ``_STOPS`` int32[R] cell codes ``(y * Cx + x) * Cz + z`` (-1: none).
    """
    num_words, size_x, size_z = words.shape
    flat = [words[w].reshape(-1) for w in range(num_words)]
    n = dx.shape[0]
    par_x, par_z = jnp.abs(dx) < 1e-7, jnp.abs(dz) < 1e-7
    inv_x, inv_z = _safe_inv(dx), _safe_inv(dz)
    delta_x = jnp.where(par_x, _BIG, jnp.abs(inv_x))
    delta_z = jnp.where(par_z, _BIG, jnp.abs(inv_z))
    step_x = jnp.where(dx > 0, 1, -1)
    step_z = jnp.where(dz > 0, 1, -1)
    descending = dy < 0
    cx0 = jnp.floor(origin[0]).astype(jnp.int32)
    cz0 = jnp.floor(origin[2]).astype(jnp.int32)
    # ray parameter of the next x (z) column boundary
    t_x = jnp.where(par_x, _BIG, ((cx0 + (dx > 0)).astype(jnp.float32) - origin[0]) * inv_x)
    t_z = jnp.where(par_z, _BIG, ((cz0 + (dz > 0)).astype(jnp.float32) - origin[2]) * inv_z)
    cells_xz = size_x * size_z

    def visit(state):
        cx, cz, t_x, t_z, count, *stops = state
        # the ray is inside column (cx, cz) for t in [t_in, t_out]
        t_in = jnp.maximum(jnp.maximum(t_x - delta_x, t_z - delta_z), 0.0)
        t_out = jnp.minimum(jnp.minimum(t_x, t_z), view)
        y_a, y_b = origin[1] + dy * t_in, origin[1] + dy * t_out
        lo = jnp.maximum(jnp.floor(jnp.minimum(y_a, y_b)).astype(jnp.int32), 0)
        hi = jnp.minimum(jnp.floor(jnp.maximum(y_a, y_b)).astype(jnp.int32), size_y - 1)
        inside = (cx >= 0) & (cx < size_x) & (cz >= 0) & (cz < size_z)
        live = inside & (lo <= hi) & (t_in < view) & (count < _STOPS)
        col = jnp.clip(cx, 0, size_x - 1) * size_z + jnp.clip(cz, 0, size_z - 1)
        if num_words == 1:
            h = flat[0][col] & _bit_range(jnp.clip(lo, 0, 31), jnp.clip(hi, 0, 31))
            base = 0
        else:
            # a 32-level window starting where the ray enters the range (in travel order), from two words
            start = jnp.where(descending, jnp.maximum(hi - 31, lo), lo)
            k = start // 32
            shift = (start % 32).astype(jnp.uint32)
            w0 = jnp.zeros_like(col, jnp.uint32)
            w1 = jnp.zeros_like(col, jnp.uint32)
            for w in range(num_words):
                word = flat[w][col]
                w0 = jnp.where(k == w, word, w0)
                w1 = jnp.where(k + 1 == w, word, w1)
            upper = jnp.where(shift == 0, jnp.uint32(0), w1 << (jnp.uint32(32) - shift))
            window = (w0 >> shift) | upper
            h = window & _bit_range(jnp.zeros_like(lo), jnp.clip(jnp.minimum(hi, start + 31) - start, 0, 31))
            base = start
        h = jnp.where(live, h, jnp.uint32(0))
        y1 = _first_bit(h, descending)
        h2 = h & ~(jnp.uint32(1) << jnp.clip(y1, 0, 31).astype(jnp.uint32))
        y2 = _first_bit(h2, descending)
        has1, has2 = h != 0, h2 != 0
        xz = cx * size_z + cz
        code1 = (y1 + base) * cells_xz + xz
        code2 = (y2 + base) * cells_xz + xz
        stops = [
            jnp.where(has1 & (count == k), code1, jnp.where(has2 & (count == k - 1), code2, s))
            for k, s in enumerate(stops)
        ]
        count = count + has1.astype(jnp.int32) + has2.astype(jnp.int32)
        x_next = t_x < t_z
        cx = jnp.where(x_next, cx + step_x, cx)
        cz = jnp.where(x_next, cz, cz + step_z)
        t_x = jnp.where(x_next, t_x + delta_x, t_x)
        t_z = jnp.where(x_next, t_z, t_z + delta_z)
        return (cx, cz, t_x, t_z, count, *stops)

    def body(state):
        for _ in range(_UNROLL):
            state = visit(state)
        return state

    def alive(state):
        cx, cz, t_x, t_z, count = state[:5]
        t_in = jnp.maximum(jnp.maximum(t_x - delta_x, t_z - delta_z), 0.0)
        y = origin[1] + dy * t_in
        gone = ((y >= size_y) & ~descending) | ((y < 0) & descending)  # left the world through its top or bottom
        return (count < _STOPS) & (t_in < view) & ~gone

    init = (
        jnp.full((n,), cx0),
        jnp.full((n,), cz0),
        t_x,
        t_z,
        jnp.zeros((n,), jnp.int32),
        *[jnp.full((n,), -1, jnp.int32) for _ in range(_STOPS)],
    )
    iterations = -(-steps // _UNROLL)
    if _EARLY_EXIT:
        def cond(carry):
            i, state = carry
            return (i < iterations) & jnp.any(alive(state))

        _, final = lax.while_loop(cond, lambda c: (c[0] + 1, body(c[1])), (0, init))
    else:
        final = lax.fori_loop(0, iterations, lambda _, st: body(st), init)
    return final[5:]


def _sprite_hit(block, cx, cy, cz, origin, dx, dy, dz):
    """Nearest hit of each ray with the two crossed quads of the plant in cell (cx, cy, cz): (t, texel row, col),
    t = inf if none."""
    ox, oy, oz = origin[0], origin[1], origin[2]
    best_t = jnp.full(dx.shape, jnp.inf)
    best_r = jnp.zeros(dx.shape, jnp.int32)
    best_c = jnp.zeros(dx.shape, jnp.int32)
    mask = jnp.asarray(SPRITE_MASK.reshape(-1))
    # quad A: x - cx == z - cz; quad B: (x - cx) + (z - cz) == 1
    for num, den, mirror in (
        ((cx - cz) - (ox - oz), dx - dz, False),
        ((cx + cz + 1.0) - (ox + oz), dx + dz, True),
    ):
        t = num * _safe_inv(den)
        u = ox + dx * t - cx
        v = oy + dy * t - cy
        inside = (t > 0) & (u >= 0) & (u <= 1) & (v >= 0) & (v < 1) & (jnp.abs(den) >= 1e-7)
        c = jnp.clip(jnp.floor(u * SPRITE).astype(jnp.int32), 0, SPRITE - 1)
        c = (SPRITE - 1 - c) if mirror else c
        r = jnp.clip(SPRITE - 1 - jnp.floor(v * SPRITE).astype(jnp.int32), 0, SPRITE - 1)
        better = inside & mask[(block * SPRITE + r) * SPRITE + c] & (t < best_t)
        best_t = jnp.where(better, t, best_t)
        best_r = jnp.where(better, r, best_r)
        best_c = jnp.where(better, c, best_c)
    return best_t, best_r, best_c


def _resolve_stops(stops, crop, origin, dx, dy, dz, view: float) -> chex.Array:
    """Voxel records uint32[R] of the visible surface from the recorded stop cells: the first opaque cell, or the
    first plant whose sprite the ray hits."""
    size_x, size_y, size_z = crop.shape
    cells_xz = size_x * size_z
    crop_flat = crop.reshape(-1)
    inv = (_safe_inv(dx), _safe_inv(dy), _safe_inv(dz))
    d = (dx, dy, dz)
    record = jnp.full(dx.shape, _T_NONE, jnp.uint32)
    done = jnp.zeros(dx.shape, bool)
    for k, code in enumerate(stops):
        valid = code >= 0
        code = jnp.maximum(code, 0)
        y, xz = code // cells_xz, code % cells_xz
        x, z = xz // size_z, xz % size_z
        block = crop_flat[(x * size_y + y) * size_z + z].astype(jnp.int32)
        cell = (x.astype(jnp.float32), y.astype(jnp.float32), z.astype(jnp.float32))
        # entry into the unit cell (slab test): the face is on the axis entered last
        near = [jnp.minimum((cell[a] - origin[a]) * inv[a], (cell[a] + 1.0 - origin[a]) * inv[a]) for a in range(3)]
        axis = jnp.where(near[0] >= jnp.maximum(near[1], near[2]), 0, jnp.where(near[1] >= near[2], 1, 2))
        t_cell = jnp.maximum(jnp.maximum(jnp.maximum(near[0], near[1]), near[2]), 0.0)
        plant = jnp.asarray(BLOCK_CROSS_PLANT)[block]
        t_sprite, r, c = _sprite_hit(block, *cell, origin, *d)
        use_sprite = plant & (t_sprite < jnp.inf)
        # Past the last recorded stop nothing is known, so a missed plant there is drawn as a plant-coloured cell.
        take = valid & ~done & (~plant | use_sprite | (k == len(stops) - 1))
        t = jnp.where(use_sprite, t_sprite, t_cell)
        packed = (
            _pack_t(t, view)
            | (block.astype(jnp.uint32) << _VOX_BLOCK)
            | (axis.astype(jnp.uint32) << _VOX_AXIS)
            | (use_sprite.astype(jnp.uint32) << _VOX_SPRITE)
            | (r.astype(jnp.uint32) << _VOX_ROW)
            | (c.astype(jnp.uint32) << _VOX_COL)
        )
        record = jnp.where(take & (t <= view), packed, record)
        done = done | take
    return record


# ----------------------------------------------------------------------------------------------------------------
# Object pass (mobs and dropped items)
# ----------------------------------------------------------------------------------------------------------------
# object record: t (16 bits) | object slot (6) | box (4) | local face axis (2)
_OBJ_INDEX, _OBJ_BOX, _OBJ_AXIS = 16, 22, 26
assert MAX_BOXES <= 16


class _Objects(NamedTuple):
    row: chex.Array  # int32[O], model row
    pos: chex.Array  # float32[O, 3]
    cos: chex.Array  # float32[O], of the heading
    sin: chex.Array
    visible: chex.Array  # bool[O]
    item: chex.Array  # int32[O] (drops)
    seg: chex.Array  # int32[O], class id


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
    for t in (8, 4, 2, 1):
        if n % t == 0 and n // t >= 2:
            return t
    return n


def _tile_candidates(objs: _Objects, cam: Camera, view: float, rows: int, cols: int, slots: int):
    """Per screen tile the ``slots`` nearest objects whose projected bounding box touches it: (index, valid),
    each [rows, cols, slots]."""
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
    th, tw = cam.height // rows, cam.width // cols
    tr0 = (np.arange(rows) * th).astype(np.float32)[:, None, None]
    tc0 = (np.arange(cols) * tw).astype(np.float32)[None, :, None]
    overlap = (r0 <= tr0 + th - 1) & (r1 >= tr0) & (c0 <= tc0 + tw - 1) & (c1 >= tc0) & candidate  # [rows, cols, O]
    score, index = lax.top_k(jnp.where(overlap, -dist, -jnp.inf), slots)
    return index, score > -jnp.inf


def _trace_objects(objs: _Objects, cam: Camera, view: float) -> chex.Array:
    """Object records uint32[H, W]: the nearest box hit among each tile's candidate objects."""
    num = objs.row.shape[0]
    assert num <= 64, "object records hold 6-bit slots"
    slots = min(_TILE_OBJECTS, num)
    th, tw = _tile_size(cam.height), _tile_size(cam.width)
    rows, cols = cam.height // th, cam.width // tw
    index, valid = _tile_candidates(objs, cam, view, rows, cols, slots)
    rel = cam.eye - objs.pos
    origin_local = jnp.stack(_to_local(rel[:, 0], rel[:, 1], rel[:, 2], objs.cos, objs.sin), axis=-1)  # [O, 3]
    box_lo, box_hi = jnp.asarray(MODEL_BOX_LO), jnp.asarray(MODEL_BOX_HI)

    def tile(x):  # per-tile value [rows, cols] -> broadcast over the tile's pixels
        return x[:, None, :, None]

    def trace():
        dx, dy, dz = _rays(cam, (rows, th, cols, tw))
        best_t = jnp.full(dx.shape, jnp.inf)
        best = jnp.zeros(dx.shape, jnp.uint32)  # index | box | axis, already shifted
        for m in range(slots):
            idx = index[..., m]
            la, ly, lb = _to_local(dx, dy, dz, tile(objs.cos[idx]), tile(objs.sin[idx]))
            inv = (_safe_inv(la), _safe_inv(ly), _safe_inv(lb))
            o = origin_local[idx]  # [rows, cols, 3]
            # box faces relative to the eye in the object's frame: [rows, cols, B, 3]; invalid slots stay far away
            rel_lo = jnp.where(valid[..., m, None, None], box_lo[objs.row[idx]] - o[:, :, None, :], _FAR_BOX)
            rel_hi = jnp.where(valid[..., m, None, None], box_hi[objs.row[idx]] - o[:, :, None, :], _FAR_BOX)
            for j in range(MAX_BOXES):
                near, far = [], []
                for a in range(3):
                    t0 = tile(rel_lo[:, :, j, a]) * inv[a]
                    t1 = tile(rel_hi[:, :, j, a]) * inv[a]
                    near.append(jnp.minimum(t0, t1))
                    far.append(jnp.maximum(t0, t1))
                t_near = jnp.maximum(jnp.maximum(near[0], near[1]), near[2])
                t_far = jnp.minimum(jnp.minimum(far[0], far[1]), far[2])
                hit = (t_near <= t_far) & (t_near > 0) & (t_near < jnp.minimum(best_t, view))
                axis = jnp.where(near[0] >= jnp.maximum(near[1], near[2]), 0, jnp.where(near[1] >= near[2], 1, 2))
                info = (
                    (tile(idx).astype(jnp.uint32) << _OBJ_INDEX)
                    | jnp.uint32(j << _OBJ_BOX)
                    | (axis.astype(jnp.uint32) << _OBJ_AXIS)
                )
                best_t = jnp.where(hit, t_near, best_t)
                best = jnp.where(hit, info, best)
        return (_pack_t(best_t, view) | best).reshape(cam.height, cam.width)

    return _materialize(trace, cam.eye[0])


# ----------------------------------------------------------------------------------------------------------------
# Shading
# ----------------------------------------------------------------------------------------------------------------


def _hash3(x, y, z) -> chex.Array:
    """Deterministic pseudo-random value in [0, 1) per integer lattice point."""
    s = jnp.sin(x * 12.9898 + y * 78.233 + z * 37.719) * 43758.5453
    return s - jnp.floor(s)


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
    texel = ((block * 3 + face) * TEX + r) * TEX + c
    shade = jnp.where(axis == 0, SHADE_X, jnp.where(axis == 2, SHADE_Z, jnp.where(dy < 0, SHADE_TOP, SHADE_BOTTOM)))
    sprite = (block * SPRITE + _field(record, _VOX_ROW, 4)) * SPRITE + _field(record, _VOX_COL, 4)
    is_sprite = _field(record, _VOX_SPRITE, 1) == 1
    out = []
    for ch in range(3):
        tex = jnp.asarray(BLOCK_TEXTURE[..., ch].reshape(-1))[texel] * shade
        spr = jnp.asarray(SPRITE_RGB[..., ch].reshape(-1))[sprite] * 0.92
        out.append(jnp.where(is_sprite, spr, tex))
    return out


def _object_colour(record, objs: _Objects, cam: Camera, dx, dy, dz, view: float):
    """Surface colour (r, g, b) of object records, unfogged."""
    o = _field(record, _OBJ_INDEX, 6)
    box = _field(record, _OBJ_BOX, 4)
    axis = _field(record, _OBJ_AXIS, 2)
    t = jnp.minimum(_unpack_t(record, view), view)
    cos, sin = objs.cos[o], objs.sin[o]
    pos = objs.pos[o]
    oa, oy, ob = _to_local(cam.eye[0] - pos[..., 0], cam.eye[1] - pos[..., 1], cam.eye[2] - pos[..., 2], cos, sin)
    da, dly, db = _to_local(dx, dy, dz, cos, sin)
    flat_box = objs.row[o] * MAX_BOXES + box
    lo = [jnp.asarray(MODEL_BOX_LO[..., a].reshape(-1))[flat_box] for a in range(3)]
    hi = [jnp.asarray(MODEL_BOX_HI[..., a].reshape(-1))[flat_box] for a in range(3)]
    # the hit point in the object's frame, nudged inside the box so the texel lattice is stable on the face
    p = [jnp.clip(q, lo[a] + 1e-4, hi[a] - 1e-4) for a, q in enumerate((oa + da * t, oy + dly * t, ob + db * t))]
    style = jnp.asarray(MODEL_BOX_STYLE.reshape(-1))[flat_box]
    pattern = jnp.asarray(STYLE_PATTERN)[style]
    seed = o.astype(jnp.float32) * 1.7
    spots = _hash3(*(jnp.floor(q * 2.6 + 0.37 + seed) for q in p)) < jnp.asarray(STYLE_SPOTS)[style]
    u = (p[0] - lo[0]) / jnp.maximum(hi[0] - lo[0], 1e-6)
    v = (p[1] - lo[1]) / jnp.maximum(hi[1] - lo[1], 1e-6)
    front = (axis == 2) & (db < 0)  # entered through the +b face, i.e. looking at the face from the front
    eyes = front & (v > 0.52) & (v < 0.74) & (((u > 0.12) & (u < 0.32)) | ((u > 0.68) & (u < 0.88)))
    marked = ((pattern == PATTERN_SPOTS) & spots) | ((pattern == PATTERN_FACE) & eyes)
    grain = 1.0 + jnp.asarray(STYLE_NOISE)[style] * (2.0 * _hash3(*(jnp.floor(q * 10.0) for q in p)) - 1.0)
    # face normal in the world -> Minecraft's face light
    na, nb = jnp.where(axis == 0, 1.0, 0.0), jnp.where(axis == 2, 1.0, 0.0)
    nx, nz = na * cos - nb * sin, na * sin + nb * cos
    shade = jnp.where(axis == 1, jnp.where(dly < 0, SHADE_TOP, SHADE_BOTTOM), SHADE_X * nx * nx + SHADE_Z * nz * nz)
    is_item = pattern == PATTERN_ITEM
    out = []
    for ch in range(3):
        base = jnp.where(is_item, jnp.asarray(ITEM_COLOUR[:, ch])[objs.item[o]], jnp.asarray(STYLE_COLOUR[:, ch])[style])
        colour = jnp.where(marked, jnp.asarray(STYLE_SECOND[:, ch])[style], base)
        out.append(jnp.clip(colour * grain * shade, 0.0, 1.0))
    return out


def _shade(vox, obj, objs: _Objects | None, cam: Camera, origin, underwater, view: float) -> chex.Array:
    """uint32[H, W]: r | g << 8 | b << 16 | class id << 24 of the nearer of the voxel and object hits."""
    dx, dy, dz = _rays(cam)
    t_vox = _unpack_t(vox, view)
    colour = _voxel_colour(vox, origin, dx, dy, dz, view)
    seg = jnp.where(jnp.isfinite(t_vox), jnp.asarray(BLOCK_CLASS)[_field(vox, _VOX_BLOCK, 5)], SKY_CLASS)
    t = t_vox
    if objs is not None:
        t_obj = _unpack_t(obj, view)
        obj_wins = t_obj < t_vox
        obj_colour = _object_colour(obj, objs, cam, dx, dy, dz, view)
        colour = [jnp.where(obj_wins, a, b) for a, b in zip(obj_colour, colour)]
        seg = jnp.where(obj_wins, objs.seg[_field(obj, _OBJ_INDEX, 6)], seg)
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
    stop_bits = jnp.where(underwater, jnp.uint32(_STOP_BITS & ~_WATER_BIT), jnp.uint32(_STOP_BITS))
    words = _column_words(crop, stop_bits)

    steps = int(math.ceil(view * math.sqrt(2.0))) + 2  # columns a diagonal ray crosses within the view distance
    dx, dy, dz = _rays(cam, (-1,))
    rows = _ROW_CHUNK if _ROW_CHUNK and image_height % _ROW_CHUNK == 0 else image_height
    chunks = image_height // rows

    def trace_chunk(ray):
        return _trace_columns(words, origin, *ray, view, size_y, steps)

    if chunks == 1:
        stops = trace_chunk((dx, dy, dz))
    else:
        stops = lax.map(trace_chunk, tuple(c.reshape(chunks, -1) for c in (dx, dy, dz)))
        stops = tuple(s.reshape(-1) for s in stops)
    vox = _materialize(lambda: _resolve_stops(stops, crop, origin, dx, dy, dz, view), cam.eye[0])
    vox = vox.reshape(image_height, image_width)

    objs = _gather_objects(mobs, drops)
    if objs.row.shape[0] > 0:
        obj = _trace_objects(objs, cam, view)
    else:
        objs, obj = None, None
    shaded = _materialize(lambda: _shade(vox, obj, objs, cam, origin, underwater, view), cam.eye[0])
    rgb = jnp.stack([(shaded >> (8 * ch)) & jnp.uint32(0xFF) for ch in range(3)], axis=-1).astype(jnp.uint8)
    seg = (shaded >> 24).astype(jnp.int32)
    depth = _unpack_t(vox, view)
    if obj is not None:
        depth = jnp.minimum(depth, _unpack_t(obj, view))
    return Frame(rgb, seg, depth)


def render(state: WorldState, params: EnvParams) -> tuple[chex.Array, chex.Array]:
    """First-person view of the agent: (rgb uint8[H, W, 3], seg int32[H, W]) with H, W from ``params``."""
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
