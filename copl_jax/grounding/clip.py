"""The two-tower grounding model: image tower (ViT + MaskCLIP readout), temporal model, text tower, logit scale.

    params = init_grounding(key)                              # or a pretrained checkpoint
    words = target_embeddings(params, ["cow", "sheep"])       # once per task set, outside the step
    image_emb, patch_emb = encode_frames(params, rgb)         # inside the step, rgb uint8[..., H, W, 3]
    maps = task_confidence_maps(patch_emb, words, task_id)    # ConfidenceMaps of [..., Hp, Wp]

Parameters are a pytree (``GroundingParams``) whose towers carry their configs as static fields, so every function
here is pure, takes the params as its first argument and can be jitted, vmapped or differentiated as it stands.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from copl_jax.grounding.confidence import ConfidenceMaps, confidence_maps
from copl_jax.grounding.prompts import NEGATIVE_WORDS, template_tokens
from copl_jax.grounding.temporal import TemporalConfig, TemporalParams, encode_clip, init_temporal, temporal_single
from copl_jax.grounding.text import TextConfig, TextParams, init_text
from copl_jax.grounding.text import encode_text as _encode_text
from copl_jax.grounding.vit import DEFAULT_VIT, VIT_CONFIGS, ViTConfig, ViTParams, encode_image, init_vit

# MineCLIP's (and CLIP's) temperature: initialised to 1/0.07, never sharper than 1/100.
LOGIT_SCALE_INIT = math.log(1 / 0.07)
LOGIT_SCALE_MAX = math.log(100.0)


@dataclasses.dataclass(frozen=True)
class GroundingConfig:
    image: ViTConfig = DEFAULT_VIT
    temporal: TemporalConfig = TemporalConfig()
    text: TextConfig = TextConfig()

    def __post_init__(self):
        dims = {"image": self.image.embed_dim, "temporal": self.temporal.embed_dim, "text": self.text.embed_dim}
        if len(set(dims.values())) != 1:
            raise ValueError(f"the towers must share one embedding dim, got {dims}")

    @property
    def embed_dim(self) -> int:
        return self.image.embed_dim


# One grounding model per named ViT size; the temporal and text towers are the same small ones for all.
GROUNDING_CONFIGS: dict[str, GroundingConfig] = {name: GroundingConfig(image=vit) for name, vit in VIT_CONFIGS.items()}
# Both feed-forwards at half width (mlp_ratio 2): less grounding work at the same 10 x 16 map
# (docs/performance.md); pretrain.py can warm-start it from the default model (layers.shrink_mlp).
GROUNDING_CONFIGS["40x64/p4/mlp2"] = GroundingConfig(image=dataclasses.replace(VIT_CONFIGS["40x64/p4"], mlp_ratio=2),
                                                     temporal=TemporalConfig(mlp_ratio=2))


@struct.dataclass
class GroundingParams:
    image: ViTParams
    temporal: TemporalParams
    text: TextParams
    logit_scale: jax.Array  # float32[], the raw learned value; read it through ``clamped_logit_scale``

    @property
    def config(self) -> GroundingConfig:
        return GroundingConfig(self.image.config, self.temporal.config, self.text.config)


def init_grounding(key: jax.Array, config: GroundingConfig = GroundingConfig()) -> GroundingParams:
    """Fresh weights for every tower, logit scale at ln(1/0.07)."""
    k_image, k_temporal, k_text = jax.random.split(key, 3)
    return GroundingParams(
        image=init_vit(k_image, config.image),
        temporal=init_temporal(k_temporal, config.temporal),
        text=init_text(k_text, config.text),
        logit_scale=jnp.asarray(LOGIT_SCALE_INIT, jnp.float32),
    )


def clamped_logit_scale(params: GroundingParams) -> jax.Array:
    """float32[]: the log inverse temperature, clamped at ln(100) (no gradient past the clamp, as in CLIP)."""
    return jnp.minimum(params.logit_scale, LOGIT_SCALE_MAX)


def encode_frames(params: GroundingParams, rgb: jax.Array) -> tuple[jax.Array, jax.Array]:
    """rgb uint8[..., H, W, 3] -> (image_emb float[..., D], patch_emb float[..., Hp, Wp, D]).

    ``image_emb`` is the ViT's CLS embedding: the per-frame feature for the policy and for ``encode_video``.
    ``patch_emb`` is the MaskCLIP readout passed through the temporal model one patch at a time, which puts it in
    the space of video and text embeddings (the paper's alignment step)."""
    image_emb, patch_emb = encode_image(params.image, rgb)
    return image_emb, temporal_single(params.temporal, patch_emb)


def encode_video(params: GroundingParams, frame_embs: jax.Array) -> jax.Array:
    """frame_embs float[..., T, D] (T <= 16, image embeddings of consecutive frames) -> float[..., D]."""
    return encode_clip(params.temporal, frame_embs)


def encode_text(params: GroundingParams, tokens: jax.Array) -> jax.Array:
    """tokens int32[..., L] -> float[..., D], one embedding per sentence (not normalised)."""
    return _encode_text(params.text, tokens)


def text_embedding(params: GroundingParams, prompt_tokens: jax.Array) -> jax.Array:
    """The template ensemble: prompt_tokens int32[..., 85, L] (``prompts.template_tokens``) -> unit float[..., D].

    Each sentence embedding is normalised, the 85 are averaged, and the mean is normalised again."""
    return template_ensemble(encode_text(params, prompt_tokens))


def template_ensemble(sentences: jax.Array) -> jax.Array:
    """float[..., 85, D] sentence embeddings of one word's templates -> that word's unit float[..., D]."""
    sentences = sentences / jnp.linalg.norm(sentences, axis=-1, keepdims=True)
    mean = sentences.mean(axis=-2)
    return mean / jnp.linalg.norm(mean, axis=-1, keepdims=True)


_text_embedding = jax.jit(text_embedding)


def embed_words(params: GroundingParams, words: Sequence[str]) -> jax.Array:
    """float[N, D]: the unit template-ensemble embedding of each word (tokenised here, embedded in one jit call)."""
    return _text_embedding(params, jax.device_put(template_tokens(words, params.text.config.context_length)))


@struct.dataclass
class TargetEmbeddings:
    """The text side of grounding for a set of target words: computed once per task set, outside the step."""

    targets: tuple[str, ...] = struct.field(pytree_node=False)
    negatives: tuple[str, ...] = struct.field(pytree_node=False)
    target: jax.Array  # float[N, D], unit
    negative: jax.Array  # float[K, D], unit, one row per negative word shared by all targets
    negative_mask: jax.Array  # bool[N, K]: False where the negative word is that row's target (removed)
    logit_scale: jax.Array  # float32[], clamped


def target_words(targets: Sequence[str], negative_words: Sequence[str] = NEGATIVE_WORDS) -> tuple[str, ...]:
    """The words ``target_embeddings`` embeds, in the order of its ``word_emb`` rows: targets, then negatives."""
    return tuple(dict.fromkeys(tuple(targets) + tuple(negative_words)))


def target_embeddings(params: GroundingParams, targets: Sequence[str],
                      negative_words: Sequence[str] = NEGATIVE_WORDS, word_emb=None) -> TargetEmbeddings:
    """Embed ``targets`` and ``negative_words`` in one call; each target's own word is masked out of its
    negatives, so every task keeps the same K and a batch of environments can index the table by task id.

    ``word_emb``: float[len(target_words(targets, negative_words)), D], the words' ``template_ensemble``
    embeddings when the caller computed them in a program of its own (the trainer embeds all its text in one)."""
    targets, negatives = tuple(targets), tuple(dict.fromkeys(negative_words))
    words = target_words(targets, negatives)
    # the glue is NumPy: eager jnp ops compile one program each
    emb = np.asarray(embed_words(params, words) if word_emb is None else word_emb)
    if emb.shape[0] != len(words):
        raise ValueError(f"word_emb has {emb.shape[0]} rows for the {len(words)} words {words}")
    index = {w: i for i, w in enumerate(words)}
    return TargetEmbeddings(
        targets=targets,
        negatives=negatives,
        target=jax.device_put(emb[[index[w] for w in targets]]),
        negative=jax.device_put(emb[[index[w] for w in negatives]]),
        negative_mask=jax.device_put(np.array([[n != t for n in negatives] for t in targets], bool).reshape(
            len(targets), len(negatives))),
        logit_scale=jax.device_put(np.minimum(np.asarray(params.logit_scale), LOGIT_SCALE_MAX).astype(np.float32)),
    )


def task_confidence_maps(patch_emb: jax.Array, words: TargetEmbeddings, target_index: jax.Array) -> ConfidenceMaps:
    """patch_emb float[..., Hp, Wp, D], target_index int[] (row of ``words.targets``) -> ConfidenceMaps [..., Hp, Wp].

    vmap over environments with ``in_axes=(0, None, 0)`` for a per-environment task."""
    return confidence_maps(patch_emb, words.target[target_index], words.negative, words.logit_scale,
                           words.negative_mask[target_index])
