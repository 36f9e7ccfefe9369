"""Expert clips for grounding pretraining (video-text pairs; the CLIP-like model itself is ``clip``): 16-frame
windows of the privileged expert doing an instruction of one of ``CLIP_TASK_SETS``, captioned with that instruction
either as given ("hunt a cow") or in MineCLIP's long form ("hunt a cow on plains with a diamond sword").

    envs, sources = make_clip_sources()
    rgb, caption = sample_clips(key, envs, sources, per_source=1, image_hw=(40, 64))   # caption: caption_table() rows
"""

from __future__ import annotations

from collections.abc import Sequence

import chex
import jax
import jax.numpy as jnp
from flax import struct

from copl_jax.grounding.captions import CLIP_TASK_SETS, instruction_captions, long_instruction
from copl_jax.grounding.scenes import PRETRAIN_SEED
from copl_jax.world import expert
from copl_jax.world.render import render
from copl_jax.world.state import EnvParams, WorldState

CLIP_FRAMES = 16  # MineCLIP's window
CLIP_WARMUP = 4  # expert steps before the window, so clips are not all the first turn after reset


@struct.dataclass
class ClipSource:
    """One task set's environment for expert clips; ``caption_ids`` maps its task ids to ``instruction_captions``."""

    params: EnvParams
    caption_ids: chex.Array  # int32[T, 2]: (short, long) caption row of each instruction of the set


def make_clip_sources(seed: int = PRETRAIN_SEED, pool_size: int = 8, task_sets: Sequence[str] = CLIP_TASK_SETS
                      ) -> tuple[tuple, tuple[ClipSource, ...]]:
    """(envs, sources): one environment per task set, terrain seeded by ``seed``; caption rows index
    ``instruction_captions(task_sets)``."""
    from copl_jax.world import make

    captions = instruction_captions(task_sets)
    envs, sources = [], []
    for name in task_sets:
        env, params = make(name, seed=seed, pool_size=pool_size)
        ids = [[captions.index(i.text), captions.index(long_instruction(i.text, i.biome, i.held_item))]
               for i in env.instructions]
        envs.append(env)
        sources.append(ClipSource(params, jnp.asarray(ids, jnp.int32)))
    return tuple(envs), tuple(sources)


def expert_clip(key: chex.PRNGKey, env, params: EnvParams, frames: int = CLIP_FRAMES, warmup: int = CLIP_WARMUP,
                image_hw: tuple[int, int] | None = None) -> tuple[chex.Array, chex.Array]:
    """The expert plays a fresh episode: (rgb uint8[frames, H, W, 3], task_id int32[]) after ``warmup`` steps."""
    if image_hw is not None:
        params = params.replace(image_height=image_hw[0], image_width=image_hw[1])
    k_reset, k_run = jax.random.split(key)
    state = env.reset_state(k_reset, params)

    def step(state: WorldState, k):
        k_act, k_env = jax.random.split(k)
        action = expert.act(k_act, state, params)
        _, state, *_ = env.step_env(k_env, state, action, params)
        return state, None

    keys = jax.random.split(k_run, warmup + frames)
    state, _ = jax.lax.scan(step, state, keys[:warmup])

    def rendered_step(state, k):
        rgb, _ = render(state, params)
        return step(state, k)[0], rgb

    _, rgb = jax.lax.scan(rendered_step, state, keys[warmup:])
    return rgb, state.task_id


def sample_clips(key: chex.PRNGKey, envs, sources: Sequence[ClipSource], per_source: int,
                 image_hw: tuple[int, int]) -> tuple[chex.Array, chex.Array]:
    """``per_source`` clips from each source: (rgb uint8[E, 16, H, W, 3], caption row int32[E]), E = sources x
    per_source; each clip's caption is its instruction in the short or the long form, at random."""
    rgbs, captions = [], []
    for i, (env, source) in enumerate(zip(envs, sources)):
        k_clip, k_form = jax.random.split(jax.random.fold_in(key, i))
        rgb, task = jax.vmap(lambda k: expert_clip(k, env, source.params, image_hw=image_hw))(
            jax.random.split(k_clip, per_source))
        form = jax.random.bernoulli(k_form, 0.5, (per_source,)).astype(jnp.int32)
        rgbs.append(rgb)
        captions.append(source.caption_ids[task, form])
    return jnp.concatenate(rgbs), jnp.concatenate(captions)
