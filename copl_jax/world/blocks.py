"""Block and item types of the voxel world, and the rule tables indexed by their ids.

A new block is one row in ``_BLOCK_ROWS``; every rule (collision, what the centre ray stops at, breaking time,
the drop, the colour) is read from the arrays built from it, never from a branch on an id.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

# --------------------------------------------------------------------------------------------------------------
# Items (inventory and dropped items). Tools come first so the held item is an item id too.
# --------------------------------------------------------------------------------------------------------------
ITEM_NAMES = (
    "none",
    "diamond_sword",
    "bucket",
    "shears",
    "golden_axe",
    "diamond_shovel",
    "milk_bucket",
    "water_bucket",
    "wool",
    "mushroom",
    "red_flower",
    "yellow_flower",
    "blue_flower",
    "white_flower",
    "leaves",
    "sand",
    "dirt",
    "log",
    "cobblestone",
)
ITEM = {name: i for i, name in enumerate(ITEM_NAMES)}
NUM_ITEMS = len(ITEM_NAMES)

# Tool classes decide which blocks a held item mines faster.
TOOL_CLASS_NAMES = ("none", "shovel", "axe", "pickaxe", "shears", "sword")
TOOL_CLASS = {name: i for i, name in enumerate(TOOL_CLASS_NAMES)}


class _ItemRow(NamedTuple):
    tool_class: str
    mining_speed: float  # Minecraft's tool speed multiplier on blocks of its class (hand = 1)
    attack_damage: float  # hit points taken from a mob per hit (Minecraft 1.9+ values)


_ITEM_ROWS = {
    "none": _ItemRow("none", 1.0, 1.0),
    "diamond_sword": _ItemRow("sword", 1.5, 7.0),
    "bucket": _ItemRow("none", 1.0, 1.0),
    "shears": _ItemRow("shears", 15.0, 1.0),
    "golden_axe": _ItemRow("axe", 12.0, 7.0),
    "diamond_shovel": _ItemRow("shovel", 8.0, 5.5),
}
ITEM_TOOL_CLASS = np.array(
    [TOOL_CLASS[_ITEM_ROWS.get(n, _ITEM_ROWS["none"]).tool_class] for n in ITEM_NAMES], np.int32
)
ITEM_MINING_SPEED = np.array([_ITEM_ROWS.get(n, _ITEM_ROWS["none"]).mining_speed for n in ITEM_NAMES], np.float32)
ITEM_ATTACK_DAMAGE = np.array([_ITEM_ROWS.get(n, _ITEM_ROWS["none"]).attack_damage for n in ITEM_NAMES], np.float32)

# --------------------------------------------------------------------------------------------------------------
# Blocks
# --------------------------------------------------------------------------------------------------------------
UNBREAKABLE = math.inf


class _BlockRow(NamedTuple):
    name: str
    solid: bool  # collides with the agent, mobs and drops
    targetable: bool  # the attack ray stops here (plants have hit boxes in Minecraft; air and water do not)
    hardness: float  # Minecraft hardness; inf = unbreakable
    tool_class: str  # the tool class that speeds breaking up
    drop: str  # item left on the ground when broken by attack
    colour: tuple[int, int, int]  # mean colour, for the renderer's textures and the README
    cross_plant: bool  # drawn as a small plant rather than a full cube


_BLOCK_ROWS = (
    _BlockRow("air", False, False, UNBREAKABLE, "none", "none", (0, 0, 0), False),
    _BlockRow("grass", True, True, 0.6, "shovel", "dirt", (95, 159, 53), False),
    _BlockRow("dirt", True, True, 0.5, "shovel", "dirt", (134, 96, 67), False),
    _BlockRow("sand", True, True, 0.5, "shovel", "sand", (219, 207, 163), False),
    _BlockRow("stone", True, True, 1.5, "pickaxe", "cobblestone", (125, 125, 125), False),
    _BlockRow("water", False, False, UNBREAKABLE, "none", "none", (47, 67, 244), False),
    _BlockRow("log", True, True, 2.0, "axe", "log", (102, 81, 51), False),
    _BlockRow("leaves", True, True, 0.2, "shears", "none", (60, 120, 30), False),
    _BlockRow("red_flower", False, True, 0.0, "none", "red_flower", (200, 30, 30), True),
    _BlockRow("yellow_flower", False, True, 0.0, "none", "yellow_flower", (240, 220, 40), True),
    _BlockRow("blue_flower", False, True, 0.0, "none", "blue_flower", (70, 110, 230), True),
    _BlockRow("white_flower", False, True, 0.0, "none", "white_flower", (235, 235, 235), True),
    _BlockRow("tall_grass", False, True, 0.0, "none", "none", (80, 140, 45), True),
    _BlockRow("red_mushroom", False, True, 0.0, "none", "mushroom", (190, 40, 40), True),
    _BlockRow("bedrock", True, True, UNBREAKABLE, "none", "none", (40, 40, 40), False),
)

BLOCK_NAMES = tuple(r.name for r in _BLOCK_ROWS)
BLOCK = {name: i for i, name in enumerate(BLOCK_NAMES)}
NUM_BLOCKS = len(BLOCK_NAMES)

BLOCK_SOLID = np.array([r.solid for r in _BLOCK_ROWS], bool)
BLOCK_TARGETABLE = np.array([r.targetable for r in _BLOCK_ROWS], bool)
BLOCK_HARDNESS = np.array([r.hardness for r in _BLOCK_ROWS], np.float32)
BLOCK_TOOL_CLASS = np.array([TOOL_CLASS[r.tool_class] for r in _BLOCK_ROWS], np.int32)
BLOCK_DROP = np.array([ITEM[r.drop] for r in _BLOCK_ROWS], np.int32)
BLOCK_COLOUR = np.array([r.colour for r in _BLOCK_ROWS], np.uint8)
BLOCK_CROSS_PLANT = np.array([r.cross_plant for r in _BLOCK_ROWS], bool)
# Opaque for rendering and line of sight: everything solid (leaves included, as in "fast" graphics).
BLOCK_OPAQUE = BLOCK_SOLID.copy()

# What a shears "use" on a block yields (leaves give themselves, as in Minecraft); 0 = nothing, block stays.
BLOCK_SHEAR_DROP = np.zeros(NUM_BLOCKS, np.int32)
BLOCK_SHEAR_DROP[BLOCK["leaves"]] = ITEM["leaves"]


def breaking_steps(hardness: float, mining_speed: float) -> int:
    """Consecutive attack steps (ticks) to break a block: Minecraft's 1.5 s per hardness point over the tool speed,
    plus the first tick on which damage starts. Hardness 0 breaks on the first attack."""
    if math.isinf(hardness):
        return np.iinfo(np.int32).max
    if hardness <= 0.0:
        return 1
    return 1 + math.ceil(20.0 * 1.5 * hardness / mining_speed - 1e-6)  # tolerate float32 table values


def _break_table() -> np.ndarray:
    """BREAK_STEPS[block, held_item]: attack steps to break ``block`` holding ``held_item``."""
    table = np.zeros((NUM_BLOCKS, NUM_ITEMS), np.int32)
    for b in range(NUM_BLOCKS):
        for i in range(NUM_ITEMS):
            right_tool = ITEM_TOOL_CLASS[i] == BLOCK_TOOL_CLASS[b] and BLOCK_TOOL_CLASS[b] != TOOL_CLASS["none"]
            speed = float(ITEM_MINING_SPEED[i]) if right_tool else 1.0
            table[b, i] = breaking_steps(float(BLOCK_HARDNESS[b]), speed)
    return table


BREAK_STEPS = _break_table()
# Stone (and anything needing a pickaxe) drops nothing without one, as in Minecraft.
BLOCK_NEEDS_TOOL = BLOCK_TOOL_CLASS == TOOL_CLASS["pickaxe"]

# --------------------------------------------------------------------------------------------------------------
# Biomes
# --------------------------------------------------------------------------------------------------------------
BIOME_NAMES = ("plains", "forest", "flower_forest", "river")
BIOME = {name: i for i, name in enumerate(BIOME_NAMES)}
NUM_BIOMES = len(BIOME_NAMES)

# The rule tables as JAX arrays, so jitted code can index them with traced ids (np.asarray gives them back).
# jax.device_put, not jnp.asarray: in this jax the latter compiles a small program per array.
import jax  # noqa: E402

ITEM_TOOL_CLASS, ITEM_MINING_SPEED, ITEM_ATTACK_DAMAGE = map(jax.device_put, (ITEM_TOOL_CLASS, ITEM_MINING_SPEED,
                                                                              ITEM_ATTACK_DAMAGE))
BLOCK_SOLID, BLOCK_TARGETABLE, BLOCK_OPAQUE, BLOCK_CROSS_PLANT, BLOCK_NEEDS_TOOL = map(
    jax.device_put, (BLOCK_SOLID, BLOCK_TARGETABLE, BLOCK_OPAQUE, BLOCK_CROSS_PLANT, BLOCK_NEEDS_TOOL))
BLOCK_HARDNESS, BLOCK_TOOL_CLASS, BLOCK_DROP, BLOCK_SHEAR_DROP, BREAK_STEPS, BLOCK_COLOUR = map(
    jax.device_put, (BLOCK_HARDNESS, BLOCK_TOOL_CLASS, BLOCK_DROP, BLOCK_SHEAR_DROP, BREAK_STEPS, BLOCK_COLOUR))
