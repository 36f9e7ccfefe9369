"""Confidence maps: per patch, the probability that the target word is what the patch shows.

    maps = confidence_maps(patch_emb, target_emb, negative_embs, logit_scale)
    policy_input = maps.confidence               # the raw map: the policy's task representation
    reward_map = denoise(*maps)                  # zeroed where a negative wins, binarised at tau: the focal reward's

All functions are pure jnp, broadcast over leading axes of ``patch_emb`` and compose with ``jit`` and ``vmap``
(vmap over per-environment targets).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

DENOISE_TAU = 0.2  # the paper's threshold


class ConfidenceMaps(NamedTuple):
    confidence: jax.Array  # float[..., Hp, Wp]: the target's softmax probability on each patch
    target_is_argmax: jax.Array  # bool[..., Hp, Wp]: no negative word beats the target there (ties go to it)


def _unit(x: jax.Array) -> jax.Array:
    return x / jnp.linalg.norm(x, axis=-1, keepdims=True)


def word_probabilities(patch_emb: jax.Array, word_embs: jax.Array, logit_scale: jax.Array,
                       word_mask: jax.Array | None = None) -> jax.Array:
    """softmax over words of ``exp(logit_scale) * cos(patch, word)``.

    patch_emb float[..., D], word_embs float[W, D], logit_scale float[] (log of the inverse temperature, already
    clamped), word_mask bool[W] (False drops a word from the softmax) -> float[..., W]."""
    logits = jnp.exp(logit_scale) * (_unit(patch_emb) @ _unit(word_embs).T)
    if word_mask is not None:
        logits = jnp.where(word_mask, logits, -jnp.inf)
    return jax.nn.softmax(logits, axis=-1)


def confidence_maps(patch_emb: jax.Array, target_emb: jax.Array, negative_embs: jax.Array, logit_scale: jax.Array,
                    negative_mask: jax.Array | None = None) -> ConfidenceMaps:
    """The raw map and where the target is the most probable word.

    patch_emb float[..., Hp, Wp, D], target_emb float[D], negative_embs float[K, D], logit_scale float[],
    negative_mask bool[K] (False removes a negative, e.g. the target itself from a shared list, keeping K fixed
    for vmap over tasks) -> ConfidenceMaps of [..., Hp, Wp]."""
    words = jnp.concatenate([target_emb[None], negative_embs], axis=0)
    mask = None if negative_mask is None else jnp.concatenate([jnp.ones((1,), bool), negative_mask])
    probs = word_probabilities(patch_emb, words, logit_scale, mask)
    target, negatives = probs[..., 0], probs[..., 1:]
    # A removed negative has probability exactly 0, so it can never beat the target.
    best_negative = negatives.max(axis=-1, initial=0.0)
    return ConfidenceMaps(target, target >= best_negative)


def confidence_map(patch_emb: jax.Array, target_emb: jax.Array, negative_embs: jax.Array, logit_scale: jax.Array,
                   negative_mask: jax.Array | None = None) -> jax.Array:
    """float[..., Hp, Wp]: the target's column of the softmax (see ``confidence_maps``)."""
    return confidence_maps(patch_emb, target_emb, negative_embs, logit_scale, negative_mask).confidence


def denoise(confidence: jax.Array, target_is_argmax: jax.Array, tau: float = DENOISE_TAU) -> jax.Array:
    """The reward's map: 1 where the target is the argmax word and its probability exceeds ``tau``, else 0.

    confidence float[..., Hp, Wp], target_is_argmax bool[..., Hp, Wp] -> float[..., Hp, Wp] of 0s and 1s."""
    return ((confidence > tau) & target_is_argmax).astype(confidence.dtype)


def oracle_confidence_map(seg: jax.Array, target_class_ids: jax.Array, patch: int) -> jax.Array:
    """UPPER BOUND for experiments, from ground truth: the fraction of each patch's pixels showing the target.

    seg int32[..., H, W] (the renderer's class ids), target_class_ids int[C] (e.g. ``targets.target_class_ids``;
    pad with -1 to a fixed C for vmap over tasks), patch: static pixel side -> float32[..., H/patch, W/patch]."""
    h, w = seg.shape[-2:]
    if h % patch or w % patch:
        raise ValueError(f"segmentation {h}x{w} is not divisible into {patch}-pixel patches")
    ids = jnp.asarray(target_class_ids)
    is_target = (seg[..., None] == ids).any(axis=-1).astype(jnp.float32)
    blocks = is_target.reshape(*seg.shape[:-2], h // patch, patch, w // patch, patch)
    return blocks.mean(axis=(-3, -1))
