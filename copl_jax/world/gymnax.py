"""The world as a gymnax ``Environment`` (optional extra ``gymnax``: ``pip install -e ".[gymnax]"``).

    from copl_jax.world import gymnax as world_gymnax
    env, params = world_gymnax.make("hunt_cow")
    obs, state = env.reset(key, params)
    obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)

It follows gymnax's own contract (gymnax >= 1.1): subclasses implement ``reset_env`` and a five-value ``step_env``
(obs, state, reward, terminated, info), and gymnax's inherited ``step`` adds the time limit (``is_truncated``: the
instruction's ``max_steps``), auto-resets finished episodes and returns six values, with the pre-reset observation in
``info["final_observation"]``. Code written for the five-value ``step`` of gymnax 0.x and PureJaxRL's ``ppo.py``
(obs, state, reward, done, info) wraps the env in ``gymnax.wrappers.LegacyStepAPIWrapper``.

Actions. The world's MultiDiscrete [12, 3] action (movement, interaction: ``MOVE_NAMES``, ``INTERACT_NAMES``) is, by
default (``actions="discrete"``), one ``Discrete(36)`` index ``a = 3 * move + interact``: ``decode_action`` gives
``[a // 3, a % 3]``, ``encode_action`` the inverse. ``actions="tuple"`` gives ``Tuple(Discrete(12), Discrete(3))``
instead, for a factorised policy; ``step`` then takes a pair or an int array [2]. A jitted step cannot raise, so an
index outside the space (after the int32 cast, which truncates a float toward zero) is taken as the no-op: a flat
index outside 0..35 as [0, 0], a tuple component outside its range as 0. That is what the world itself does with it,
and it keeps ``prev_action`` inside the observation space. Check with ``env.action_space(params).contains(a)``.

Observations (``observation=``):
- ``"vector"`` (default): ``Box`` float32[38], the world's observation fields cast to float and concatenated in the
  order of ``VECTOR_SLICES`` (compass 4, gps 3, voxels 27 block ids, biome, prev_action 2, task_id), with per-entry
  bounds. Works with ``FlattenObservationWrapper``, ``LogWrapper`` and an MLP as PureJaxRL's ``ppo.py`` has it.
- ``"pixels"``: ``Box`` uint8[H, W, 3], the first-person frame (rendering on). It carries no instruction: for task
  sets of several instructions use ``"dict"``.
- ``"dict"``: ``Dict`` of the world's fields by name (``voxels``/``prev_action`` int32 ``Box``, ``biome``/``task_id``
  ``Discrete``), with ``rgb`` uint8[H, W, 3] when made with ``render=True``. ``LogWrapper`` works with it,
  ``FlattenObservationWrapper`` (Box only) does not.
With an image, gymnax's ``step`` renders twice per step (the stepped and the reset frame, as its auto-reset computes
both); ``VoxelWorld.step`` renders once, for training at full speed.
"""

from __future__ import annotations

from typing import Any

import chex
import jax.numpy as jnp
import numpy as np
from gymnax.environments import environment, spaces

from copl_jax.world.blocks import NUM_BIOMES, NUM_BLOCKS
from copl_jax.world.env import VoxelWorld
from copl_jax.world.env import make as make_world
from copl_jax.world.physics import ACTION_DIMS
from copl_jax.world.state import EnvParams, Observation, WorldState

NUM_MOVES, NUM_INTERACTS = ACTION_DIMS
NUM_ACTIONS = NUM_MOVES * NUM_INTERACTS
OBSERVATIONS = ("vector", "pixels", "dict")
ACTIONS = ("discrete", "tuple")

_FIELD_SIZES = (("compass", 4), ("gps", 3), ("voxels", 27), ("biome", 1), ("prev_action", 2), ("task_id", 1))
_offsets = np.cumsum([0] + [n for _, n in _FIELD_SIZES])
VECTOR_SLICES = {name: slice(int(a), int(b)) for (name, _), a, b in zip(_FIELD_SIZES, _offsets[:-1], _offsets[1:])}
VECTOR_SIZE = int(_offsets[-1])


def encode_action(move: chex.Array, interact: chex.Array) -> chex.Array:
    """The flat ``Discrete(36)`` index of (movement, interaction)."""
    return jnp.asarray(move, jnp.int32) * NUM_INTERACTS + jnp.asarray(interact, jnp.int32)


def decode_action(action: chex.Array) -> chex.Array:
    """int32[..., 2] (movement, interaction) of flat indices ``action``; an index outside 0..35 gives [0, 0]."""
    a = jnp.asarray(action, jnp.int32)
    pair = jnp.stack([a // NUM_INTERACTS, a % NUM_INTERACTS], axis=-1)
    return jnp.where(((a >= 0) & (a < NUM_ACTIONS))[..., None], pair, 0)


def _vector_bounds(num_tasks: int) -> tuple[np.ndarray, np.ndarray]:
    low, high = np.zeros(VECTOR_SIZE, np.float32), np.zeros(VECTOR_SIZE, np.float32)
    for name, lo, hi in (("compass", -1.0, 1.0), ("gps", 0.0, 1.0), ("voxels", 0, NUM_BLOCKS - 1),
                         ("biome", 0, NUM_BIOMES - 1), ("task_id", 0, num_tasks - 1)):
        low[VECTOR_SLICES[name]], high[VECTOR_SLICES[name]] = lo, hi
    high[VECTOR_SLICES["prev_action"]] = (NUM_MOVES - 1, NUM_INTERACTS - 1)
    return low, high


class VoxelGymnaxEnv(environment.Environment[WorldState, EnvParams]):
    """A ``VoxelWorld`` and its ``EnvParams`` as a gymnax ``Environment``; the state is the world's ``WorldState``.

    ``observation`` is one of ``OBSERVATIONS``, ``actions`` one of ``ACTIONS`` (module docstring). The params'
    ``render`` flag is set from ``observation``: off for ``"vector"``, on for ``"pixels"``, as given for ``"dict"``.
    """

    def __init__(self, world: VoxelWorld, params: EnvParams, observation: str = "vector", actions: str = "discrete"):
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation={observation!r}; accepted: {', '.join(map(repr, OBSERVATIONS))}")
        if actions not in ACTIONS:
            raise ValueError(f"actions={actions!r}; accepted: {', '.join(map(repr, ACTIONS))}")
        super().__init__()
        self.world = world
        self.observation = observation
        self.actions = actions
        render = {"vector": False, "pixels": True, "dict": params.render}[observation]
        self._params = params.replace(render=render)

    # ------------------------------------------------------------------------------------------------ gymnax API
    @property
    def default_params(self) -> EnvParams:
        return self._params

    @property
    def name(self) -> str:
        return f"copl_jax/{self.world.name}"

    @property
    def num_actions(self) -> int:
        """Distinct actions: 12 movements x 3 interactions (the ``Discrete`` size; both ``actions`` modes)."""
        return NUM_ACTIONS

    def reset_env(self, key: chex.PRNGKey, params: EnvParams) -> tuple[Any, WorldState]:
        state = self.world.reset_state(key, params)
        return self._convert(self.world.observe(state, params)), state

    def step_env(self, key: chex.PRNGKey, state: WorldState, action: Any, params: EnvParams):
        """One tick of the world without auto-reset or time limit: (obs, state, reward, terminated, info)."""
        obs, state, reward, terminated, _, info = self.world.step_env(key, state, self.world_action(action), params)
        return self._convert(obs), state, reward, terminated, info

    def is_truncated(self, state: WorldState, params: EnvParams) -> chex.Array:
        """The instruction's step budget is spent (the world counts steps in ``state.step_count``)."""
        return state.step_count >= params.tasks.max_steps[state.task_id]

    def observe(self, key: chex.PRNGKey, state: WorldState, action: Any, params: EnvParams) -> Any:
        del key, action
        return self._convert(self.world.observe(state, params))

    def action_space(self, params: EnvParams | None = None) -> spaces.Space:
        if self.actions == "tuple":
            return spaces.Tuple([spaces.Discrete(NUM_MOVES), spaces.Discrete(NUM_INTERACTS)])
        return spaces.Discrete(NUM_ACTIONS)

    def observation_space(self, params: EnvParams | None = None) -> spaces.Space:
        params = self._params if params is None else params
        image = spaces.Box(0, 255, (params.image_height, params.image_width, 3), jnp.uint8)
        if self.observation == "vector":
            low, high = _vector_bounds(params.num_tasks)
            return spaces.Box(low, high, (VECTOR_SIZE,), jnp.float32)
        if self.observation == "pixels":
            return image
        fields = {
            "compass": spaces.Box(-1.0, 1.0, (4,), jnp.float32),
            "gps": spaces.Box(0.0, 1.0, (3,), jnp.float32),
            "voxels": spaces.Box(0, NUM_BLOCKS - 1, (27,), jnp.int32),
            "biome": spaces.Discrete(NUM_BIOMES),
            "prev_action": spaces.Box(0, np.array([NUM_MOVES - 1, NUM_INTERACTS - 1]), (2,), jnp.int32),
            "task_id": spaces.Discrete(params.num_tasks),
        }
        if params.render:
            fields["rgb"] = image
        return spaces.Dict(fields)

    # ------------------------------------------------------------------------------------------------ conversions
    def world_action(self, action: Any) -> chex.Array:
        """The world's int32[2] action of an action of this env's space (out of range -> no-op, module docstring)."""
        if self.actions == "discrete":
            return decode_action(action)
        pair = jnp.stack([jnp.asarray(action[0], jnp.int32), jnp.asarray(action[1], jnp.int32)])
        return jnp.where((pair >= 0) & (pair < jnp.array(ACTION_DIMS)), pair, 0)

    def _convert(self, obs: Observation) -> Any:
        if self.observation == "pixels":
            return obs.rgb
        if self.observation == "vector":
            return jnp.concatenate([jnp.ravel(getattr(obs, name)).astype(jnp.float32) for name, _ in _FIELD_SIZES])
        out = {name: getattr(obs, name) for name, _ in _FIELD_SIZES}
        if obs.rgb is not None:
            out["rgb"] = obs.rgb
        return out


def make(task: str, *, observation: str = "vector", actions: str = "discrete",
         **overrides) -> tuple[VoxelGymnaxEnv, EnvParams]:
    """The gymnax env of task set ``task`` and its default params; ``overrides`` go to ``copl_jax.world.make``.

    ``render=True`` is for ``observation="dict"`` (adds ``rgb``); ``"pixels"`` renders anyway, ``"vector"`` never.
    """
    if observation not in OBSERVATIONS:
        raise ValueError(f"observation={observation!r}; accepted: {', '.join(map(repr, OBSERVATIONS))}")
    if actions not in ACTIONS:
        raise ValueError(f"actions={actions!r}; accepted: {', '.join(map(repr, ACTIONS))}")
    render = overrides.get("render")
    if observation == "vector" and render:
        raise ValueError("render=True with observation='vector', which holds no image; accepted: "
                         "observation='pixels', or observation='dict' with render=True")
    if observation == "pixels" and render is False:
        raise ValueError("render=False with observation='pixels', which is the rendered frame; accepted: render=True "
                         "or left out")
    if observation == "pixels":
        overrides["render"] = True
    world, params = make_world(task, **overrides)
    env = VoxelGymnaxEnv(world, params, observation=observation, actions=actions)
    return env, env.default_params


__all__ = ["ACTIONS", "NUM_ACTIONS", "OBSERVATIONS", "VECTOR_SIZE", "VECTOR_SLICES", "VoxelGymnaxEnv",
           "decode_action", "encode_action", "make"]
