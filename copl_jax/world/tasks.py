"""Every task setting of the paper's appendix tables, as data.

A task set is one or more instructions; ``reset`` draws one uniformly per episode. Single tasks are sets of one.
In a domain, killing (acquiring) the target of another of its instructions, or an instruction's distraction item,
ends the episode with no reward.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from copl_jax.world.blocks import BIOME, BLOCK, ITEM, NUM_ITEMS
from copl_jax.world.mob_types import MOB, NUM_MOB_KINDS
from copl_jax.world.physics import INTERACT
from copl_jax.world.state import TaskTable


@dataclasses.dataclass(frozen=True)
class Instruction:
    text: str  # the instruction as given to the agent ("hunt a cow")
    target_word: str  # the object the agent must aim at ("cow"): what grounding looks for
    biome: str
    mobs: tuple[str, ...]  # animals placed around the agent at reset
    spawn_range: float  # blocks
    held_item: str  # the inventory: one tool in hand
    max_steps: int
    kill: str = ""  # success: kill an animal of this kind ...
    acquire: str = ""  # ... or get this item into the inventory
    distraction: str = ""  # an item whose acquisition fails the episode (unseen harvest domain)

    @property
    def action(self) -> str:
        """The interaction the task needs: 'attack' or 'use'."""
        return "use" if self.acquire in ("milk_bucket", "water_bucket", "wool", "mushroom", "leaves") else "attack"


def _hunt(animal: str, mobs: tuple[str, ...], spawn_range: float, max_steps: int) -> Instruction:
    word = animal.replace("_", " ")
    return Instruction(f"hunt a {word}", word, "plains", mobs, spawn_range, "diamond_sword", max_steps, kill=animal)


_FARM = ("cow", "sheep", "pig")
_HUNT_SEEN = ("cow", "sheep", "pig", "chicken")
_HUNT_UNSEEN = ("mushroom_cow", "spider", "llama", "horse")
_HARVEST_UNSEEN_MOBS = ("cow", "sheep", "mushroom_cow")

MILK = Instruction("milk a cow", "cow", "plains", _FARM, 10, "bucket", 200, acquire="milk_bucket")
SHEAR = Instruction("shear a sheep", "sheep", "plains", _FARM, 10, "shears", 200, acquire="wool")
FLOWER = Instruction("harvest a flower", "flower", "flower_forest", _FARM, 10, "none", 200, acquire="red_flower")
LEAVES = Instruction("harvest leaves", "leaves", "flower_forest", _FARM, 10, "shears", 200, acquire="leaves")

TASKS: dict[str, tuple[Instruction, ...]] = {
    "hunt_cow": (_hunt("cow", _FARM, 7, 200),),
    "hunt_sheep": (_hunt("sheep", _FARM, 7, 200),),
    "hunt_pig": (_hunt("pig", _FARM, 7, 200),),
    "hunt_chicken": (_hunt("chicken", ("cow", "sheep", "chicken"), 7, 200),),
    "hunt_cow_double": (_hunt("cow", _FARM * 2, 10, 200),),
    "hunt_sheep_double": (_hunt("sheep", _FARM * 2, 10, 200),),
    "milk_cow": (MILK,),
    "shear_sheep": (SHEAR,),
    "chop_tree": (Instruction("chop a tree", "tree", "forest", _FARM, 7, "golden_axe", 200, acquire="log"),),
    "hunting": tuple(_hunt(a, _HUNT_SEEN, 10, 500) for a in _HUNT_SEEN),
    "hunting_unseen": tuple(
        _hunt(a, _HUNT_UNSEEN, 10, 500 if a == "mushroom_cow" else 800) for a in _HUNT_UNSEEN
    ),
    "harvest": (MILK, SHEAR, FLOWER, LEAVES),
    "harvest_unseen": (
        Instruction("harvest water", "water", "river", _HARVEST_UNSEEN_MOBS, 10, "bucket", 200,
                    acquire="water_bucket", distraction="milk_bucket"),
        Instruction("shear a mushroom cow", "mushroom cow", "plains", _HARVEST_UNSEEN_MOBS, 10, "shears", 200,
                    acquire="mushroom", distraction="wool"),
        Instruction("collect sand", "sand", "river", _HARVEST_UNSEEN_MOBS, 10, "diamond_shovel", 200,
                    acquire="sand", distraction="dirt"),
        Instruction("collect dirt", "dirt", "river", _HARVEST_UNSEEN_MOBS, 10, "diamond_shovel", 200,
                    acquire="dirt", distraction="sand"),
    ),
}

# The block a target item comes from and the animal it comes from, for distances and the expert.
_ITEM_SOURCE_BLOCK = {"log": "log", "red_flower": "red_flower", "leaves": "leaves", "water_bucket": "water",
                      "sand": "sand", "dirt": "dirt"}
_ITEM_SOURCE_MOB = {"milk_bucket": "cow", "wool": "sheep", "mushroom": "mushroom_cow"}


def check_task_name(name: str) -> tuple[Instruction, ...]:
    """The instructions of task set ``name``; ``ValueError`` naming it and the accepted names otherwise."""
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; accepted tasks: {', '.join(sorted(TASKS))}")
    return TASKS[name]


def build_task_table(instructions: tuple[Instruction, ...], max_mobs: int) -> tuple[TaskTable, list[str]]:
    """Arrays for ``instructions`` and the biome of each terrain slot they use."""
    biomes = sorted({i.biome for i in instructions}, key=lambda b: BIOME[b])
    n = len(instructions)
    spawn = np.full((n, max_mobs), -1, np.int32)
    fail_mobs = np.zeros((n, NUM_MOB_KINDS), bool)
    fail_items = np.zeros((n, NUM_ITEMS), bool)
    for t, ins in enumerate(instructions):
        if len(ins.mobs) > max_mobs:
            raise ValueError(f"instruction {ins.text!r} places {len(ins.mobs)} animals; max_mobs={max_mobs} is too few")
        spawn[t, : len(ins.mobs)] = [MOB[m] for m in ins.mobs]
        for other in instructions:
            if other is ins:
                continue
            if other.kill and other.kill != ins.kill:
                fail_mobs[t, MOB[other.kill]] = True
            if other.acquire and other.acquire != ins.acquire:
                fail_items[t, ITEM[other.acquire]] = True
        if ins.distraction:
            fail_items[t, ITEM[ins.distraction]] = True
    table = TaskTable(
        biome_slot=np.array([biomes.index(i.biome) for i in instructions], np.int32),
        biome=np.array([BIOME[i.biome] for i in instructions], np.int32),
        spawn_kinds=spawn,
        spawn_range=np.array([i.spawn_range for i in instructions], np.float32),
        held_item=np.array([ITEM[i.held_item] for i in instructions], np.int32),
        max_steps=np.array([i.max_steps for i in instructions], np.int32),
        target_mob=np.array([MOB[i.kill] if i.kill else -1 for i in instructions], np.int32),
        target_item=np.array([ITEM[i.acquire] if i.acquire else -1 for i in instructions], np.int32),
        target_block=np.array([BLOCK[_ITEM_SOURCE_BLOCK[i.acquire]] if i.acquire in _ITEM_SOURCE_BLOCK else -1
                               for i in instructions], np.int32),
        target_source_mob=np.array([MOB[_ITEM_SOURCE_MOB[i.acquire]] if i.acquire in _ITEM_SOURCE_MOB else -1
                                    for i in instructions], np.int32),
        fail_mobs=fail_mobs,
        fail_items=fail_items,
        interaction=np.array([INTERACT[i.action] for i in instructions], np.int32),
    )
    return table, biomes
