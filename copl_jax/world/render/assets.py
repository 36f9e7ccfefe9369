"""The renderer's host tables, built once with NumPy at import: colours, block textures, plant sprites, the box
models of the animals and dropped items, and their shading inputs packed into uint32 words."""

from __future__ import annotations

import zlib
from typing import NamedTuple

import numpy as np

from copl_jax.world import blocks as _blocks
from copl_jax.world import classes as _classes
from copl_jax.world import mob_types as _mob_types
from copl_jax.world.blocks import BLOCK, BLOCK_NAMES, ITEM_NAMES, NUM_BLOCKS, NUM_ITEMS
from copl_jax.world.mob_types import MOB, MOB_NAMES

# Host copies of the rule tables: the renderer's own tables are built from them with NumPy at import.
BLOCK_COLOUR = np.asarray(_blocks.BLOCK_COLOUR)
BLOCK_CROSS_PLANT = np.asarray(_blocks.BLOCK_CROSS_PLANT)
BLOCK_OPAQUE = np.asarray(_blocks.BLOCK_OPAQUE)
BLOCK_CLASS = np.asarray(_classes.BLOCK_CLASS)
MOB_CLASS = np.asarray(_classes.MOB_CLASS)
MOB_COLOUR = np.asarray(_mob_types.MOB_COLOUR)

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
