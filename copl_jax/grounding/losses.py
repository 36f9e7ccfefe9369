"""The loss terms of grounding pretraining, each a pure function of embeddings and image-level labels.

The weights that combine them, and what each one is for, are ``pretrain.PretrainConfig``'s and ``pretrain``'s
docstring: ``clip_loss`` (scene captions), ``mil_scores``/``mil_loss`` (the multiple-instance loss on the
MaskCLIP readout, with its own ``MilHead`` calibration; ``word_embeddings`` gives its words), ``readout_mil_loss``
and ``explain_loss`` (the confidence map's softmax readout), ``sparsity_loss``, ``expand_loss``, ``area_loss``,
``region_split`` (crops of the patch grid with labels of their own) and ``video_loss`` (expert clips against every
instruction caption).
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import optax
from flax import struct

from copl_jax.grounding.captions import labels_from_counts, word_pixel_counts
from copl_jax.grounding.clip import GroundingParams, clamped_logit_scale, encode_text, encode_video
from copl_jax.grounding.prompts import NUM_TEMPLATES
from copl_jax.grounding.vit import encode_image


@struct.dataclass
class MilHead:
    """The multiple-instance loss's own calibration (not part of the model: the map uses the softmax readout)."""

    scale: chex.Array  # float32[]
    bias: chex.Array  # float32[]



def _unit(x):
    return x / jnp.linalg.norm(x, axis=-1, keepdims=True)


def clip_loss(a: chex.Array, b: chex.Array, logit_scale: chex.Array, same: chex.Array) -> chex.Array:
    """Symmetric softmax loss; a, b float[B, D]; same bool[B, B] marks pairs that are positives of each other
    (the diagonal, and rows with identical captions)."""
    logits = jnp.exp(logit_scale) * _unit(a) @ _unit(b).T
    target = same / same.sum(-1, keepdims=True)
    return 0.5 * (optax.softmax_cross_entropy(logits, target).mean()
                  + optax.softmax_cross_entropy(logits.T, target.T).mean())


def mil_scores(patch_emb: chex.Array, word_emb: chex.Array, head: MilHead) -> chex.Array:
    """patch_emb float[B, Hp, Wp, D], word_emb float[W, D] -> float[B, W]: scaled max over patches of cos."""
    cos = jnp.einsum("bhwd,kd->bhwk", _unit(patch_emb), _unit(word_emb))
    return head.scale * cos.max(axis=(1, 2)) + head.bias


def mil_loss(scores: chex.Array, labels: chex.Array, known: chex.Array) -> chex.Array:
    """Per-word sigmoid loss against the image-level labels, averaged over the known (image, word) pairs."""
    loss = optax.sigmoid_binary_cross_entropy(scores, labels.astype(jnp.float32))
    return jnp.sum(loss * known) / jnp.maximum(known.sum(), 1)


def word_embeddings(params: GroundingParams, key: chex.PRNGKey, word_tokens: chex.Array, k: int) -> chex.Array:
    """word_tokens int32[W, 85, L] -> float[W, D]: each word's mean unit embedding over ``k`` random templates."""
    w = word_tokens.shape[0]
    pick = jax.random.randint(key, (w, k), 0, NUM_TEMPLATES)
    tokens = jnp.take_along_axis(word_tokens, pick[:, :, None], axis=1)  # [W, k, L]
    return _unit(_unit(encode_text(params, tokens)).mean(axis=1))


def readout_mil_loss(patch_emb: chex.Array, word_emb: chex.Array, logit_scale: chex.Array, labels: chex.Array,
                     known: chex.Array) -> chex.Array:
    """The multiple-instance loss on the confidence map's own quantity.

    Per patch, the softmax over all vocabulary words of ``exp(logit_scale) * cos`` (what ``confidence_maps``
    computes); per image and word, its max over patches is the probability that the word wins somewhere; a binary
    cross-entropy against the image-level labels. Why: the sigmoid MIL term alone never penalises words present in
    almost every image (sky, grass, tall grass), so they come to win the softmax on animal patches too; here a
    present animal must win at least one patch against them, and an absent word must win none.
    patch_emb float[B, Hp, Wp, D], word_emb float[W, D], labels/known bool[B, W] -> float[]."""
    logits = jnp.exp(logit_scale) * jnp.einsum("bhwd,kd->bhwk", _unit(patch_emb), _unit(word_emb))
    log_p = jax.nn.log_softmax(logits, axis=-1).max(axis=(1, 2))  # [B, W], log of the max probability
    log_not_p = jnp.log1p(-jnp.exp(jnp.minimum(log_p, -1e-6)))
    loss = -jnp.where(labels, log_p, log_not_p)
    return jnp.sum(loss * known) / jnp.maximum(known.sum(), 1)


def _readout_logits(patch_emb, word_emb, logit_scale):
    return jnp.exp(logit_scale) * jnp.einsum("bhwd,kd->bhwk", _unit(patch_emb), _unit(word_emb))


def explain_loss(patch_emb: chex.Array, word_emb: chex.Array, logit_scale: chex.Array, labels: chex.Array,
                 known: chex.Array) -> chex.Array:
    """Every patch must be explained by a word the image has: per patch, minus the log of the softmax mass (over
    all vocabulary words, as the confidence map computes it) that falls on the image's present words (and on its
    unknown ones, the slivers). An absent word is pushed down on every patch, not only on its best one, so it
    cannot win patches anywhere; nothing here says which present word a patch belongs to (image-level labels
    only). patch_emb float[B, Hp, Wp, D], word_emb float[W, D], labels/known bool[B, W] -> float[]."""
    logits = _readout_logits(patch_emb, word_emb, logit_scale)
    allowed = (labels | ~known)[:, None, None, :]
    in_image = jax.nn.logsumexp(jnp.where(allowed, logits, -jnp.inf), axis=-1)
    return jnp.mean(jax.nn.logsumexp(logits, axis=-1) - in_image)


def sparsity_loss(patch_emb: chex.Array, word_emb: chex.Array, logit_scale: chex.Array, labels: chex.Array,
                  foreground: chex.Array) -> chex.Array:
    """An area prior: the mean over patches of the softmax probability of each present foreground word (animals,
    flowers, items), averaged over those (image, word) pairs. Small, against the readout term's "win one patch",
    it keeps a word from spreading over the ground around it. foreground bool[W] -> float[]."""
    probs = jax.nn.softmax(_readout_logits(patch_emb, word_emb, logit_scale), axis=-1).mean(axis=(1, 2))
    sel = labels & foreground[None]
    return jnp.sum(probs * sel) / jnp.maximum(sel.sum(), 1)


def expand_loss(patch_emb: chex.Array, word_emb: chex.Array, logit_scale: chex.Array, labels: chex.Array,
                stuff: chex.Array, sharpness: float) -> chex.Array:
    """Stuff (sky, grass, water, sand, leaves, ...) is not one thing in one patch: a present stuff word's score is
    a log-sum-exp pooling of its per-patch softmax probability, ``log(mean_p exp(r * prob)) / r`` (between the
    mean and the max), and the loss is minus its log, averaged over present (image, stuff word) pairs. A word then
    gains by winning all of its region, so sky contests the patches that leaves would otherwise take in every
    forest picture; which patches it wins is still left to the model (image-level labels only).
    stuff bool[W] -> float[]."""
    probs = jax.nn.softmax(_readout_logits(patch_emb, word_emb, logit_scale), axis=-1)
    n = probs.shape[1] * probs.shape[2]
    pooled = (jax.nn.logsumexp(sharpness * probs, axis=(1, 2)) - jnp.log(n)) / sharpness  # [B, W]
    sel = labels & stuff[None]
    loss = -jnp.log(jnp.maximum(pooled, 1e-6))
    return jnp.sum(loss * sel) / jnp.maximum(sel.sum(), 1)


def area_loss(patch_emb: chex.Array, word_emb: chex.Array, logit_scale: chex.Array, counts: chex.Array,
              labels: chex.Array, pixels: int) -> chex.Array:
    """How much of the picture each present word holds, an image-level quantity like its caption: the mean over
    patches of the word's softmax probability should match the share of the picture's pixels it covers. Why: the
    readout term asks a present word to win one patch, and grass (present in almost every picture) may explain all
    the others, so a cow kept its head and lost its body to grass; an area target makes the cow claim as many
    patches as it covers, which ones is still the model's to find. Absolute difference of logs, floored at half a
    patch. counts int32[B, W] pixels per word, ``pixels`` = H * W."""
    probs = jax.nn.softmax(_readout_logits(patch_emb, word_emb, logit_scale), axis=-1).mean(axis=(1, 2))
    floor = 0.5 / (patch_emb.shape[1] * patch_emb.shape[2])
    gap = jnp.abs(jnp.log(probs + floor) - jnp.log(counts / pixels + floor))
    return jnp.sum(gap * labels) / jnp.maximum(labels.sum(), 1)


def region_split(patch_emb: chex.Array, seg: chex.Array, patch: int, regions: int | tuple[int, int],
                 largest_crop: bool = False) -> tuple[chex.Array, chex.Array, chex.Array, chex.Array]:
    """Cut every frame into ``regions`` crops of its patch grid (``R`` gives R x R, ``(R, C)`` R rows by C
    columns), each with the labels it would have as a picture of its own: (patch_emb float[B * R * C, Hp / R,
    Wp / C, D], labels, known bool[B * R * C, W], pixel counts int32[B * R * C, W]).

    A crop's labels are image-level labels of a smaller picture (which words cover half a patch somewhere in it),
    the same kind of label as the whole frame's, never a patch's; they break co-occurrences (a crop of a forest
    frame below the horizon shows leaves without sky). The patches still come from one forward pass over the whole
    frame, so they carry the frame's context, as at evaluation. ``largest_crop``: a word present in the whole frame
    is also present in the crop that holds most of its pixels, even when that crop's share is under half a patch:
    a small thing cut by a crop border (a chicken of 8-25 pixels across two 8 x 16 crops) would otherwise be
    "unknown" in every crop it touches and "absent" in all the others, so the crops would only push it down.
    patch_emb float[B, Hp, Wp, D], seg int32[B, H, W]."""
    b, hp, wp, d = patch_emb.shape
    rows, cols = (regions, regions) if isinstance(regions, int) else regions
    if hp % rows or wp % cols:
        raise ValueError(f"regions={regions} does not divide the {hp} x {wp} patch grid")
    rh, rw = hp // rows, wp // cols
    crops = patch_emb.reshape(b, rows, rh, cols, rw, d).transpose(0, 1, 3, 2, 4, 5)
    seg_crops = seg.reshape(b, rows, rh * patch, cols, rw * patch).transpose(0, 1, 3, 2, 4)
    counts = word_pixel_counts(seg_crops).reshape(b * rows * cols, -1)
    labels, known = labels_from_counts(counts, patch)
    if largest_crop:
        per_frame = counts.reshape(b, rows * cols, -1)
        frame_present = labels_from_counts(per_frame.sum(axis=1), patch)[0][:, None]  # [B, 1, W]
        largest = (per_frame == per_frame.max(axis=1, keepdims=True)) & (per_frame > 0) & frame_present
        labels = labels | largest.reshape(labels.shape)
        known = known | labels
    return crops.reshape(-1, rh, rw, d), labels, known, counts


def video_loss(params: GroundingParams, rgb: chex.Array, caption: chex.Array, caption_tokens: chex.Array
               ) -> chex.Array:
    """rgb uint8[E, T, H, W, 3], caption int32[E] (rows of caption_tokens) -> softmax loss over all captions."""
    frame_emb = jax.lax.stop_gradient(encode_image(params.image, rgb)[0])  # the ViT learns from the frame terms
    video = encode_video(params, frame_emb)
    text = encode_text(params, caption_tokens)
    logits = jnp.exp(clamped_logit_scale(params)) * _unit(video) @ _unit(text).T
    return optax.softmax_cross_entropy_with_integer_labels(logits, caption).mean()
