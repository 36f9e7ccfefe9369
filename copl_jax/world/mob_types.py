"""Animal kinds and their rule table: size, health, speeds and what a bucket or shears gets from them.

A new animal is one row in ``_MOB_ROWS``. Sizes and health are Minecraft's; speeds are in blocks per step
(one step = one 50 ms game tick, as in MineDojo), chosen below the agent's sprint (0.281) so that a fleeing
animal can be caught.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from copl_jax.world.blocks import ITEM


class _MobRow(NamedTuple):
    name: str
    width: float  # hit box side (x and z), blocks
    height: float  # hit box height, blocks
    health: float  # hit points (diamond sword: 7 per hit)
    wander_speed: float  # blocks per step while wandering
    flee_speed: float  # blocks per step while panicking
    milk_item: str  # what "use" with an empty bucket yields
    shear_item: str  # what "use" with shears yields
    sheared_kind: str  # the kind it becomes once sheared ("" = itself, marked sheared)
    colour: tuple[int, int, int]  # main body colour (the renderer adds the details)


_MOB_ROWS = (
    _MobRow("cow", 0.9, 1.4, 10.0, 0.05, 0.15, "milk_bucket", "none", "", (70, 50, 35)),
    _MobRow("sheep", 0.9, 1.3, 8.0, 0.05, 0.15, "none", "wool", "", (230, 230, 230)),
    _MobRow("pig", 0.9, 0.9, 10.0, 0.05, 0.15, "none", "none", "", (240, 160, 160)),
    _MobRow("chicken", 0.4, 0.7, 4.0, 0.04, 0.14, "none", "none", "", (250, 250, 250)),
    _MobRow("mushroom_cow", 0.9, 1.4, 10.0, 0.05, 0.15, "milk_bucket", "mushroom", "cow", (170, 20, 20)),
    _MobRow("spider", 1.4, 0.9, 16.0, 0.06, 0.17, "none", "none", "", (50, 42, 35)),
    _MobRow("llama", 0.9, 1.87, 22.0, 0.05, 0.16, "none", "none", "", (200, 180, 130)),
    _MobRow("horse", 1.3965, 1.6, 22.0, 0.06, 0.18, "none", "none", "", (140, 90, 50)),
)

MOB_NAMES = tuple(r.name for r in _MOB_ROWS)
MOB = {name: i for i, name in enumerate(MOB_NAMES)}
NUM_MOB_KINDS = len(MOB_NAMES)

MOB_WIDTH = np.array([r.width for r in _MOB_ROWS], np.float32)
MOB_HEIGHT = np.array([r.height for r in _MOB_ROWS], np.float32)
MOB_HEALTH = np.array([r.health for r in _MOB_ROWS], np.float32)
MOB_WANDER_SPEED = np.array([r.wander_speed for r in _MOB_ROWS], np.float32)
MOB_FLEE_SPEED = np.array([r.flee_speed for r in _MOB_ROWS], np.float32)
MOB_MILK_ITEM = np.array([ITEM[r.milk_item] for r in _MOB_ROWS], np.int32)
MOB_SHEAR_ITEM = np.array([ITEM[r.shear_item] for r in _MOB_ROWS], np.int32)
MOB_SHEARED_KIND = np.array([MOB[r.sheared_kind] if r.sheared_kind else i for i, r in enumerate(_MOB_ROWS)], np.int32)
MOB_COLOUR = np.array([r.colour for r in _MOB_ROWS], np.uint8)

# Behaviour constants shared by all kinds (Minecraft's, in ticks).
HURT_COOLDOWN_STEPS = 10  # invulnerability after a hit: hits inside it do nothing
PANIC_STEPS = 60  # how long a hurt animal flees
WANDER_START_PROB = 1.0 / 40.0  # per idle step, chance to start a walk
WANDER_MIN_STEPS, WANDER_MAX_STEPS = 20, 60

# The rule tables as JAX arrays, so jitted code can index them with traced ids (np.asarray gives them back).
# jax.device_put, not jnp.asarray: in this jax the latter compiles a small program per array.
import jax  # noqa: E402

(MOB_WIDTH, MOB_HEIGHT, MOB_HEALTH, MOB_WANDER_SPEED, MOB_FLEE_SPEED, MOB_MILK_ITEM, MOB_SHEAR_ITEM, MOB_SHEARED_KIND,
 MOB_COLOUR) = map(jax.device_put, (MOB_WIDTH, MOB_HEIGHT, MOB_HEALTH, MOB_WANDER_SPEED, MOB_FLEE_SPEED, MOB_MILK_ITEM,
                                    MOB_SHEAR_ITEM, MOB_SHEARED_KIND, MOB_COLOUR))
