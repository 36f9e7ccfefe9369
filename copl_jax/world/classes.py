"""One class-id space for everything a pixel can show: sky, every block but air, every animal, dropped items.

The renderer's ground-truth segmentation, the grounding model's evaluation and the oracle confidence map all use
these ids.
"""

from __future__ import annotations

import jax
import numpy as np

from copl_jax.world.blocks import BLOCK_NAMES, NUM_BLOCKS
from copl_jax.world.mob_types import MOB_NAMES, NUM_MOB_KINDS

CLASS_NAMES = ("sky", *BLOCK_NAMES[1:], *MOB_NAMES, "item")
CLASS = {name: i for i, name in enumerate(CLASS_NAMES)}
NUM_CLASSES = len(CLASS_NAMES)

SKY_CLASS = 0
# BLOCK_CLASS[block_id] -> class id (air maps to sky: a ray that sees only air sees the sky)
BLOCK_CLASS = jax.device_put(np.array([SKY_CLASS] + [CLASS[n] for n in BLOCK_NAMES[1:]], np.int32))
assert BLOCK_CLASS.shape == (NUM_BLOCKS,)
MOB_CLASS = jax.device_put(np.array([CLASS[n] for n in MOB_NAMES], np.int32))
assert MOB_CLASS.shape == (NUM_MOB_KINDS,)
ITEM_CLASS = CLASS["item"]
