"""Prompt templates for text embeddings, and the negative words the confidence map's softmax competes against.

A word's text embedding is the ensemble over ``TEMPLATES`` (MaskCLIP's 85: CLIP's 80 ImageNet templates plus 5
scene templates). ``NEGATIVE_WORDS`` plays the part of the paper's 72-word list (TF-IDF over Minecraft video
subtitles): here, the canonical name of every kind of thing this world can show, so each patch has a word of its
own to go to. The target is removed from the list at use time.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from copl_jax.grounding.targets import TARGET_WORDS
from copl_jax.grounding.tokenizer import CONTEXT_LENGTH, tokenize

# CLIP's 80 prompt templates for ImageNet zero-shot classification (Radford et al. 2021), in their order.
CLIP_IMAGENET_TEMPLATES = (
    "a bad photo of a {}.", "a photo of many {}.", "a sculpture of a {}.", "a photo of the hard to see {}.",
    "a low resolution photo of the {}.", "a rendering of a {}.", "graffiti of a {}.", "a bad photo of the {}.",
    "a cropped photo of the {}.", "a tattoo of a {}.", "the embroidered {}.", "a photo of a hard to see {}.",
    "a bright photo of a {}.", "a photo of a clean {}.", "a photo of a dirty {}.", "a dark photo of the {}.",
    "a drawing of a {}.", "a photo of my {}.", "the plastic {}.", "a photo of the cool {}.",
    "a close-up photo of a {}.", "a black and white photo of the {}.", "a painting of the {}.",
    "a painting of a {}.", "a pixelated photo of the {}.", "a sculpture of the {}.", "a bright photo of the {}.",
    "a cropped photo of a {}.", "a plastic {}.", "a photo of the dirty {}.", "a jpeg corrupted photo of a {}.",
    "a blurry photo of the {}.", "a photo of the {}.", "a good photo of the {}.", "a rendering of the {}.",
    "a {} in a video game.", "a photo of one {}.", "a doodle of a {}.", "a close-up photo of the {}.",
    "a photo of a {}.", "the origami {}.", "the {} in a video game.", "a sketch of a {}.", "a doodle of the {}.",
    "a origami {}.", "a low resolution photo of a {}.", "the toy {}.", "a rendition of the {}.",
    "a photo of the clean {}.", "a photo of a large {}.", "a rendition of a {}.", "a photo of a nice {}.",
    "a photo of a weird {}.", "a blurry photo of a {}.", "a cartoon {}.", "art of a {}.", "a sketch of the {}.",
    "a embroidered {}.", "a pixelated photo of a {}.", "itap of the {}.", "a jpeg corrupted photo of the {}.",
    "a good photo of a {}.", "a plushie {}.", "a photo of the nice {}.", "a photo of the small {}.",
    "a photo of the weird {}.", "the cartoon {}.", "art of the {}.", "a drawing of the {}.",
    "a photo of the large {}.", "a black and white photo of a {}.", "the plushie {}.", "a dark photo of a {}.",
    "itap of a {}.", "graffiti of the {}.", "a toy {}.", "itap of my {}.", "a photo of a cool {}.",
    "a photo of a small {}.", "a tattoo of the {}.",
)
# MaskCLIP's additions for dense prediction: the object is part of a scene, not the whole picture.
SCENE_TEMPLATES = (
    "there is a {} in the scene.", "there is the {} in the scene.", "this is a {} in the scene.",
    "this is the {} in the scene.", "this is one {} in the scene.",
)
TEMPLATES = CLIP_IMAGENET_TEMPLATES + SCENE_TEMPLATES
NUM_TEMPLATES = len(TEMPLATES)
assert NUM_TEMPLATES == 85 and len(set(TEMPLATES)) == 85

# One name per kind of thing on screen (targets.CLASS_WORD): all flower colours are "flower", because "harvest a
# flower" accepts any, and a per-colour negative would take a flower's patches away from its own target; a log is
# "tree", the name instructions use. Distinct animals stay distinct ("cow" stays a negative for "mushroom cow").
NEGATIVE_WORDS: tuple[str, ...] = TARGET_WORDS

# The paper's list as printed in its appendix (71 words, although the text around it speaks of 72), for
# comparison experiments; most of these things do not exist in this world.
PAPER_NEGATIVE_WORDS = (
    "diamond", "block", "village", "house", "iron", "farm", "chest", "dragon", "redstone", "water", "tree",
    "zombie", "sword", "stone", "door", "armor", "lava", "fish", "portal", "chicken", "wood", "wall", "glass",
    "cave", "stair", "bed", "torch", "fire", "creeper", "island", "food", "slab", "book", "head", "button", "apple",
    "skeleton", "potion", "spider", "egg", "pickaxe", "arrow", "boat", "horse", "hopper", "box", "wool", "table",
    "seed", "cow", "brick", "trap", "dog", "bow", "dirt", "roof", "leaves", "sand", "window", "bucket", "coal",
    "hole", "pig", "ice", "bone", "stick", "flower", "tower", "sheep", "grass", "sky",
)


def negatives_for(target: str, negative_words: Sequence[str] = NEGATIVE_WORDS) -> tuple[str, ...]:
    """``negative_words`` without ``target`` itself, as the paper removes it before the softmax."""
    return tuple(w for w in negative_words if w != target)


def prompt_texts(word: str) -> list[str]:
    """The 85 sentences that embed ``word``."""
    return [template.format(word) for template in TEMPLATES]


def template_tokens(words: Sequence[str], context_length: int = CONTEXT_LENGTH) -> np.ndarray:
    """int32[N, 85, context_length]: every word in every template, ready for ``clip.text_embedding``."""
    flat = tokenize([text for word in words for text in prompt_texts(word)], context_length)
    return flat.reshape(len(words), NUM_TEMPLATES, context_length)
