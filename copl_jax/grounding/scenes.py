"""Random scenes for grounding pretraining, drawn, rendered and captioned inside the jitted training step.

A random world of any biome from terrain pools made once (``make_scene_worlds``), the agent at a random spawn
column with a random pose (yaw anywhere, pitch mostly in {-30, 0, 30}), animals of all eight kinds around it (mostly
in view, 1.5-12 blocks away, random headings) and sometimes a dropped item. The renderer's segmentation gives the
ground truth: every word of ``VOCAB_WORDS`` whose classes cover at least half a patch is a label (``labels``, for
the multiple-instance loss), and up to three of them, foreground things first, are written into a caption through
varied templates (``captions``). Every object class of the world appears, including those the policy never trains
on (llama, horse, spider, mushroom cow, water, sand, dirt).

    worlds = make_scene_worlds(seed=PRETRAIN_SEED)
    batch = sample_scenes(key, worlds, 64)        # Scenes: rgb uint8[64, 40, 64, 3], seg, labels, tokens
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import chex
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from copl_jax.grounding.captions import caption_tokens, word_labels
from copl_jax.world import terrain
from copl_jax.world.blocks import BIOME, BIOME_NAMES, NUM_ITEMS
from copl_jax.world.mob_types import MOB_HEALTH, MOB_HEIGHT, NUM_MOB_KINDS
from copl_jax.world.raycast import EYE_HEIGHT
from copl_jax.world.render import render_view
from copl_jax.world.state import DropState, MobState

# Terrain and keys of pretraining are seeded apart from evaluation (evaluate.EVAL_SEED) and from RL (make's seed 0).
PRETRAIN_SEED = 1000

# Scene sampling knobs.
MOB_SLOTS = 8
MOB_ALIVE_PROB = 0.6  # each slot holds an animal of a uniformly drawn kind with this chance
MOB_IN_VIEW_PROB = 0.85  # else anywhere around the agent (an animal behind it, or at the image's edge)
MOB_DISTANCE = (1.5, 12.0)  # blocks from the agent
NEAR_DISTANCE = (1.5, 4.0)  # an animal placed near (pretraining's near_prob): a chicken then covers a few patches
MOB_BEARING_SPREAD = 40.0  # degrees either side of the view direction (the horizontal half-FOV is about 48)
DROP_SLOTS = 2
DROP_PROB = 0.15
PITCHES = (-30.0, 0.0, 30.0)
PITCH_PROBS = (0.2, 0.6, 0.2)
FREE_PITCH_PROB = 0.2  # else a pitch anywhere in +-FREE_PITCH
FREE_PITCH = 40.0
# Views that break the co-occurrences a camera at eye height nearly always shows (leaves with sky in a forest,
# water with sky, sand with water at a bank), which image-level labels alone cannot pull apart: an *aerial* camera
# raised above the tree tops and looking down (canopy, water and beach with no sky), and a *zoomed* camera with a
# narrow field of view (one kind of stuff fills the frame; small animals cover whole patches). Pretraining mixes
# them in (``PretrainConfig.aerial_prob``, ``zoom_fraction``); evaluation keeps the plain eye-height camera.
AERIAL_HEIGHT = (2.0, 8.0)  # blocks above the highest block around the column (clipped below the world's top)
AERIAL_PITCH = (45.0, 85.0)  # degrees, looking down (positive pitch looks down, as in Minecraft)
ZOOM_FOV = 30.0  # vertical field of view of the zoomed camera, degrees (the default camera: 70)


@struct.dataclass
class SceneWorlds:
    """Terrain pools of every biome, stacked: N = biomes x pool worlds."""

    blocks: chex.Array  # uint8[N, X, Y, Z]
    ground_height: chex.Array  # int32[N, X, Z]
    spawnable: chex.Array  # bool[N, X, Z]
    spawn_columns: chex.Array  # int32[N, C, 2]
    biome: chex.Array  # int32[N]
    log_weight: chex.Array  # float32[N]: how often each world is drawn (log, unnormalised)
    image_height: int = struct.field(pytree_node=False, default=40)
    image_width: int = struct.field(pytree_node=False, default=64)
    vertical_fov: float = struct.field(pytree_node=False, default=70.0)
    view_distance: float = struct.field(pytree_node=False, default=24.0)


# River worlds are drawn twice as often: water, sand and dirt only show there, and only near the bank.
BIOME_WEIGHT = {"plains": 1.0, "forest": 1.0, "flower_forest": 1.0, "river": 2.0}


def make_scene_worlds(seed: int = PRETRAIN_SEED, pool_size: int = 16, world_size: int = 64, world_height: int = 24,
                      biomes: Sequence[str] = BIOME_NAMES, image_hw: tuple[int, int] = (40, 64)) -> SceneWorlds:
    """``pool_size`` worlds of each biome, generated once (make's generator, seeded by ``seed`` and the biome)."""
    shape = (world_size, world_height, world_size)
    pools = terrain.biome_pools(seed, [BIOME[b] for b in biomes], shape, pool_size)
    flat = jax.tree.map(lambda a: a.reshape(-1, *a.shape[2:]), pools)  # [biomes, pool, ...] -> [biomes * pool, ...]
    return SceneWorlds(
        blocks=flat.blocks,
        ground_height=flat.ground_height,
        spawnable=flat.spawnable,
        spawn_columns=flat.spawn_columns,
        biome=jnp.asarray(np.repeat([BIOME[b] for b in biomes], pool_size), jnp.int32),
        log_weight=jnp.asarray(np.log(np.repeat([BIOME_WEIGHT[b] for b in biomes], pool_size)), jnp.float32),
        image_height=image_hw[0],
        image_width=image_hw[1],
    )


@struct.dataclass
class Scenes:
    rgb: chex.Array  # uint8[B, H, W, 3]
    seg: chex.Array  # int32[B, H, W], class ids
    labels: chex.Array  # bool[B, NUM_WORDS]: the word covers at least half a patch
    known: chex.Array  # bool[B, NUM_WORDS]: labelled present or fully absent (slivers are unknown)
    tokens: chex.Array  # int32[B, CONTEXT_LENGTH]: the caption
    biome: chex.Array  # int32[B]


def _forward_xz(yaw_deg: chex.Array) -> tuple[chex.Array, chex.Array]:
    # yaw 0 looks along +z and grows turning right (towards -x): forward = (-sin, cos)
    r = jnp.deg2rad(yaw_deg)
    return -jnp.sin(r), jnp.cos(r)


def sample_pose(key: chex.PRNGKey, worlds: SceneWorlds) -> tuple[chex.Array, chex.Array, chex.Array, chex.Array]:
    """(world index int32[], feet position float32[3], yaw float32[], pitch float32[])."""
    k_world, k_col, k_yaw, k_pitch, k_free, k_use_free = jax.random.split(key, 6)
    world = jax.random.categorical(k_world, worlds.log_weight)
    columns = worlds.spawn_columns[world]
    col = columns[jax.random.randint(k_col, (), 0, columns.shape[0])]
    ground = worlds.ground_height[world]
    pos = jnp.array([col[0] + 0.5, ground[col[0], col[1]], col[1] + 0.5], jnp.float32)
    yaw = jax.random.uniform(k_yaw, (), minval=0.0, maxval=360.0)
    pitch = jax.random.choice(k_pitch, jnp.asarray(PITCHES), p=jnp.asarray(PITCH_PROBS))
    free = jax.random.uniform(k_free, (), minval=-FREE_PITCH, maxval=FREE_PITCH)
    pitch = jnp.where(jax.random.uniform(k_use_free) < FREE_PITCH_PROB, free, pitch)
    return world, pos, yaw, pitch


def _place_on_ground(key, worlds: SceneWorlds, world, agent_pos, yaw, n, distance, in_view_prob, spread,
                     near_prob: float = 0.0):
    """n spots on the ground around the agent: float32[n, 3] feet positions, bool[n] on free land; each spot is
    within ``NEAR_DISTANCE`` instead of ``distance`` with probability ``near_prob``."""
    k_view, k_bearing, k_any, k_dist, k_near, k_use_near = jax.random.split(key, 6)
    in_view = jax.random.uniform(k_view, (n,)) < in_view_prob
    bearing = jnp.where(in_view, yaw + jax.random.uniform(k_bearing, (n,), minval=-spread, maxval=spread),
                        jax.random.uniform(k_any, (n,), minval=0.0, maxval=360.0))
    dist = jax.random.uniform(k_dist, (n,), minval=distance[0], maxval=distance[1])
    if _may_be_positive(near_prob):
        near = jax.random.uniform(k_near, (n,), minval=NEAR_DISTANCE[0], maxval=NEAR_DISTANCE[1])
        dist = jnp.where(jax.random.uniform(k_use_near, (n,)) < near_prob, near, dist)
    fx, fz = _forward_xz(bearing)
    size_x, size_z = worlds.ground_height.shape[1:]
    x = jnp.clip(agent_pos[0] + dist * fx, 1.0, size_x - 1.0)
    z = jnp.clip(agent_pos[2] + dist * fz, 1.0, size_z - 1.0)
    ix, iz = jnp.floor(x).astype(jnp.int32), jnp.floor(z).astype(jnp.int32)
    y = worlds.ground_height[world, ix, iz].astype(jnp.float32)
    return jnp.stack([x, y, z], -1), worlds.spawnable[world, ix, iz]


def aerial_eye(key: chex.PRNGKey, blocks: chex.Array, feet: chex.Array) -> tuple[chex.Array, chex.Array]:
    """An aerial camera above the column at ``feet``: (eye float32[3], pitch float32[]), the eye
    ``AERIAL_HEIGHT`` blocks above the highest non-air block of the 3 x 3 columns around it (never inside a tree)
    and below the world's top, looking down at ``AERIAL_PITCH``."""
    k_height, k_pitch = jax.random.split(key)
    size_x, size_y, size_z = blocks.shape
    ix = jnp.clip(jnp.floor(feet[0]).astype(jnp.int32) - 1, 0, size_x - 3)
    iz = jnp.clip(jnp.floor(feet[2]).astype(jnp.int32) - 1, 0, size_z - 3)
    around = jax.lax.dynamic_slice(blocks, (ix, 0, iz), (3, size_y, 3))
    top = jnp.max(jnp.where(around != 0, jnp.arange(1, size_y + 1)[None, :, None], 0))  # air is block 0
    height = jax.random.uniform(k_height, (), minval=AERIAL_HEIGHT[0], maxval=AERIAL_HEIGHT[1])
    eye_y = jnp.minimum(jnp.maximum(top, feet[1] + EYE_HEIGHT) + height, size_y - 0.5)
    pitch = jax.random.uniform(k_pitch, (), minval=AERIAL_PITCH[0], maxval=AERIAL_PITCH[1])
    return jnp.array([feet[0], eye_y, feet[2]], jnp.float32), pitch


def aim_at(eye: chex.Array, target: chex.Array) -> tuple[chex.Array, chex.Array]:
    """(yaw, pitch) in degrees that look from ``eye`` float32[3] at ``target`` float32[3] (``_forward_xz``'s yaw;
    positive pitch looks down)."""
    d = target - eye
    yaw = jnp.rad2deg(jnp.arctan2(-d[0], d[2])) % 360.0
    pitch = jnp.rad2deg(jnp.arctan2(-d[1], jnp.hypot(d[0], d[2])))
    return yaw, pitch


def sample_scene_state(key: chex.PRNGKey, worlds: SceneWorlds, aerial_prob: float = 0.0, near_prob: float = 0.0,
                       aim_prob: float = 0.0) -> tuple:
    """A random scene: (blocks uint8[X, Y, Z], mobs, drops, eye float32[3], yaw, pitch, world index) ready for
    ``render_view``; with probability ``aerial_prob`` the camera is aerial (``aerial_eye``), each animal
    stands within ``NEAR_DISTANCE`` with probability ``near_prob``, and with probability ``aim_prob`` the camera
    turns to look at the middle of one animal drawn at random (when there is one)."""
    k_pose, k_kind, k_alive, k_mobpos, k_heading, k_drop, k_dropitem, k_droppos, k_aerial, k_use_aerial = (
        jax.random.split(key, 10))
    world, pos, yaw, pitch = sample_pose(k_pose, worlds)
    kind = jax.random.randint(k_kind, (MOB_SLOTS,), 0, NUM_MOB_KINDS)
    mob_pos, mob_ok = _place_on_ground(k_mobpos, worlds, world, pos, yaw, MOB_SLOTS, MOB_DISTANCE,
                                       MOB_IN_VIEW_PROB, MOB_BEARING_SPREAD, near_prob)
    # animals only on free land (not in a trunk, a canopy or the river)
    alive = (jax.random.uniform(k_alive, (MOB_SLOTS,)) < MOB_ALIVE_PROB) & mob_ok
    mobs = MobState(
        kind=kind, pos=mob_pos, heading=jax.random.uniform(k_heading, (MOB_SLOTS,), minval=0.0, maxval=360.0),
        health=jnp.asarray(MOB_HEALTH)[kind], hurt_timer=jnp.zeros(MOB_SLOTS, jnp.int32),
        panic_timer=jnp.zeros(MOB_SLOTS, jnp.int32), wander_timer=jnp.zeros(MOB_SLOTS, jnp.int32), alive=alive,
        sheared=jnp.zeros(MOB_SLOTS, bool),
    )
    drop_pos, drop_ok = _place_on_ground(k_droppos, worlds, world, pos, yaw, DROP_SLOTS, (1.5, 5.0), 1.0,
                                         MOB_BEARING_SPREAD)
    drops = DropState(
        item=jax.random.randint(k_dropitem, (DROP_SLOTS,), 1, NUM_ITEMS), pos=drop_pos,
        age=jnp.zeros(DROP_SLOTS, jnp.int32),
        alive=(jax.random.uniform(k_drop, (DROP_SLOTS,)) < DROP_PROB) & drop_ok,
    )
    eye = pos + jnp.array([0.0, EYE_HEIGHT, 0.0], jnp.float32)
    blocks = worlds.blocks[world]
    if _may_be_positive(aerial_prob):
        up_eye, up_pitch = aerial_eye(k_aerial, blocks, pos)
        aerial = jax.random.uniform(k_use_aerial) < aerial_prob
        eye, pitch = jnp.where(aerial, up_eye, eye), jnp.where(aerial, up_pitch, pitch)
    if _may_be_positive(aim_prob):  # keys folded in, so the draws above are the same with and without aiming
        k_pick, k_use_aim = jax.random.fold_in(key, 1), jax.random.fold_in(key, 2)
        slot = jnp.argmax(jnp.where(alive, jax.random.uniform(k_pick, (MOB_SLOTS,)), -1.0))
        middle = mob_pos[slot] + jnp.array([0.0, 0.5, 0.0]) * jnp.asarray(MOB_HEIGHT)[kind[slot]]
        aim_yaw, aim_pitch = aim_at(eye, middle)
        aim = (jax.random.uniform(k_use_aim) < aim_prob) & alive.any()
        yaw, pitch = jnp.where(aim, aim_yaw, yaw), jnp.where(aim, aim_pitch, pitch)
    return blocks, mobs, drops, eye, yaw, pitch, world


def sample_scene(key: chex.PRNGKey, worlds: SceneWorlds, patch: int, aerial_prob: float = 0.0,
                 vertical_fov: float | None = None, near_prob: float = 0.0, aim_prob: float = 0.0) -> Scenes:
    """One rendered, labelled and captioned random scene (unbatched fields of ``Scenes``); ``vertical_fov``
    defaults to the worlds' camera."""
    k_scene, k_caption = jax.random.split(key)
    blocks, mobs, drops, eye, yaw, pitch, world = sample_scene_state(k_scene, worlds, aerial_prob, near_prob,
                                                                     aim_prob)
    frame = render_view(blocks, mobs, drops, eye, yaw, pitch, image_height=worlds.image_height,
                        image_width=worlds.image_width, vertical_fov=vertical_fov or worlds.vertical_fov,
                        view_distance=worlds.view_distance)
    labels, known = word_labels(frame.seg, patch)
    return Scenes(frame.rgb, frame.seg, labels, known, caption_tokens(k_caption, labels), worlds.biome[world])


def _may_be_positive(prob) -> bool:
    """Whether the draws for ``prob`` must be built: a Python 0 skips them; a traced value may be anything (and a
    traced 0 gives exactly what the skipped draws give, as ``uniform < 0`` is never true)."""
    return isinstance(prob, jax.core.Tracer) or prob > 0.0


def check_probabilities(**values: float) -> None:
    """ValueError naming the first of ``values`` (name=value) outside [0, 1]; traced values are not checked."""
    for name, value in values.items():
        if not isinstance(value, jax.core.Tracer) and not 0.0 <= value <= 1.0:
            raise ValueError(f"{name}={value} is not a probability; accepted: 0 <= {name} <= 1")


def sample_scenes(key: chex.PRNGKey, worlds: SceneWorlds, batch: int, patch: int = 4, aerial_prob: float = 0.0,
                  zoom_fraction: float = 0.0, near_prob: float = 0.0, zoom_aim_prob: float = 0.0) -> Scenes:
    """``batch`` scenes: rgb uint8[B, H, W, 3], seg int32[B, H, W], labels/known bool[B, NUM_WORDS],
    tokens int32[B, CONTEXT_LENGTH], biome int32[B].

    The defaults give the plain eye-height camera (what evaluation uses). ``aerial_prob``: each scene's camera is
    aerial with this chance; ``zoom_fraction``: the last ``round(zoom_fraction * batch)`` scenes are rendered with
    the ``ZOOM_FOV`` camera (a second, static field of view, hence a fixed count); ``near_prob``: each animal
    stands within ``NEAR_DISTANCE`` with this chance; ``zoom_aim_prob``: each zoomed scene's camera looks straight at
    one of its animals with this chance (small animals seen large). The three chances may be traced (one compiled
    program for many settings, a traced 0 drawing what a Python 0 draws); ``zoom_fraction`` fixes a count, so it is
    a Python float."""
    check_probabilities(aerial_prob=aerial_prob, zoom_fraction=zoom_fraction, near_prob=near_prob,
                        zoom_aim_prob=zoom_aim_prob)
    zoomed = int(round(zoom_fraction * batch))
    keys = jax.random.split(key, batch)
    parts = [jax.vmap(lambda k: sample_scene(k, worlds, patch, aerial_prob, fov, near_prob, aim))(ks)
             for ks, fov, aim in ((keys[:batch - zoomed], None, 0.0), (keys[batch - zoomed:], ZOOM_FOV, zoom_aim_prob))
             if ks.shape[0]]
    return jax.tree.map(lambda *x: jnp.concatenate(x), *parts)


assert math.isclose(sum(PITCH_PROBS), 1.0)
