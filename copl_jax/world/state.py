"""The world's records: state, observation and parameters, all ``flax.struct.dataclass`` pytrees.

Coordinates: block ``(x, y, z)`` fills the unit cube ``[x, x+1) x [y, y+1) x [z, z+1)``; ``y`` is up. Angles are in
degrees with Minecraft's conventions: yaw 0 looks along +z and grows turning right; pitch grows looking down.
Sizes (world extent, mob and drop slots) are read from array shapes, so they are static under ``jit``.
"""

from __future__ import annotations

import chex
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class AgentState:
    pos: chex.Array  # float32[3], feet centre
    vel_y: chex.Array  # float32[], vertical speed, blocks per step
    yaw: chex.Array  # float32[], degrees
    pitch: chex.Array  # float32[], degrees in [-90, 90], + looks down
    on_ground: chex.Array  # bool[]
    health: chex.Array  # float32[]
    held_item: chex.Array  # int32[], item id (the tool of the task)
    inventory: chex.Array  # int32[NUM_ITEMS], counts of gathered items


@struct.dataclass
class MobState:
    kind: chex.Array  # int32[N], mob kind id
    pos: chex.Array  # float32[N, 3], feet centre
    heading: chex.Array  # float32[N], degrees, same convention as the agent's yaw
    health: chex.Array  # float32[N]
    hurt_timer: chex.Array  # int32[N], steps of invulnerability left
    panic_timer: chex.Array  # int32[N], steps of fleeing left
    wander_timer: chex.Array  # int32[N], steps of walking left (0 = standing)
    alive: chex.Array  # bool[N]
    sheared: chex.Array  # bool[N]


@struct.dataclass
class DropState:
    item: chex.Array  # int32[D]
    pos: chex.Array  # float32[D, 3]
    age: chex.Array  # int32[D], steps since dropped (pick-up needs a short delay)
    alive: chex.Array  # bool[D]


@struct.dataclass
class WorldState:
    blocks: chex.Array  # uint8[X, Y, Z]
    agent: AgentState
    mobs: MobState
    drops: DropState
    mining_block: chex.Array  # int32[3], block being broken (-1s when none)
    mining_progress: chex.Array  # int32[], consecutive attack steps on it
    prev_action: chex.Array  # int32[2]
    step_count: chex.Array  # int32[]
    task_id: chex.Array  # int32[], index of the instruction in the task set
    biome: chex.Array  # int32[]


@struct.dataclass
class Observation:
    """What the agent sees (the paper's observation space plus the previous action)."""

    compass: chex.Array  # float32[4]: sin, cos of yaw; sin, cos of pitch
    gps: chex.Array  # float32[3]: position over the world size
    voxels: chex.Array  # int32[27]: block ids of the 3 x 3 x 3 cells around the agent's feet
    biome: chex.Array  # int32[]
    prev_action: chex.Array  # int32[2]
    task_id: chex.Array  # int32[], instruction index (for one-hot baselines and bookkeeping)
    rgb: chex.Array | None = None  # uint8[H, W, 3] when rendering is on


@struct.dataclass
class TaskTable:
    """One row per instruction of the task set; reset draws a row uniformly."""

    biome_slot: chex.Array  # int32[T], which terrain pool the instruction uses
    biome: chex.Array  # int32[T]
    spawn_kinds: chex.Array  # int32[T, N], mob kind per slot, -1 = empty slot
    spawn_range: chex.Array  # float32[T]
    held_item: chex.Array  # int32[T]
    max_steps: chex.Array  # int32[T]
    target_mob: chex.Array  # int32[T], kind to kill (-1 = none)
    target_item: chex.Array  # int32[T], item to acquire (-1 = none)
    target_block: chex.Array  # int32[T], block the target item comes from (-1 = none): for distances
    target_source_mob: chex.Array  # int32[T], kind the target item comes from (-1 = none)
    fail_mobs: chex.Array  # bool[T, NUM_MOB_KINDS], killing one of these ends the episode with no reward
    fail_items: chex.Array  # bool[T, NUM_ITEMS], acquiring one of these ends the episode with no reward
    interaction: chex.Array  # int32[T], the interaction the task needs (1 attack, 2 use)


@struct.dataclass
class EnvParams:
    terrain: chex.Array  # uint8[S, P, X, Y, Z]: P pre-generated worlds for each of S biome slots
    spawn_columns: chex.Array  # int32[S, P, C, 2]: land columns near the world centre where the agent may start
    ground_height: chex.Array  # int32[S, P, X, Z]: first free cell above the ground (trees excluded)
    spawnable: chex.Array  # bool[S, P, X, Z]: a mob may start on this column
    tasks: TaskTable
    success_reward: float = struct.field(pytree_node=False, default=100.0)
    has_block_targets: bool = struct.field(pytree_node=False, default=True)  # any instruction targets a block
    reach_mob: float = struct.field(pytree_node=False, default=3.0)
    reach_block: float = struct.field(pytree_node=False, default=4.5)
    view_distance: float = struct.field(pytree_node=False, default=24.0)
    pickup_delay: int = struct.field(pytree_node=False, default=5)
    render: bool = struct.field(pytree_node=False, default=False)
    image_height: int = struct.field(pytree_node=False, default=40)
    image_width: int = struct.field(pytree_node=False, default=64)
    vertical_fov: float = struct.field(pytree_node=False, default=70.0)

    @property
    def world_shape(self) -> tuple[int, int, int]:
        return tuple(self.terrain.shape[2:5])

    @property
    def num_tasks(self) -> int:
        return self.tasks.max_steps.shape[0]

    @property
    def max_mobs(self) -> int:
        return self.tasks.spawn_kinds.shape[1]


def empty_like_inventory(num_items: int) -> chex.Array:
    return jnp.zeros((num_items,), jnp.int32)
