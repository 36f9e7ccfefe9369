"""Visual grounding: a CLIP-like model whose ViT also reads out per-patch embeddings (MaskCLIP), turned into a
confidence map of where the instruction's target is. See docs/grounding.md."""

from copl_jax.grounding.clip import (
    GROUNDING_CONFIGS,
    GroundingConfig,
    GroundingParams,
    TargetEmbeddings,
    clamped_logit_scale,
    embed_words,
    encode_frames,
    encode_text,
    encode_video,
    init_grounding,
    target_embeddings,
    task_confidence_maps,
    text_embedding,
)
from copl_jax.grounding.confidence import (
    ConfidenceMaps,
    confidence_map,
    confidence_maps,
    denoise,
    oracle_confidence_map,
)
from copl_jax.grounding.pretrained import ChecksumError, load_pretrained, read_manifest
from copl_jax.grounding.prompts import NEGATIVE_WORDS, TEMPLATES
from copl_jax.grounding.targets import TARGET_WORDS, extract_target, target_class_ids
from copl_jax.grounding.tokenizer import tokenize
from copl_jax.grounding.vit import VIT_CONFIGS, ViTConfig, encode_image

__all__ = [
    "ChecksumError",
    "ConfidenceMaps",
    "GROUNDING_CONFIGS",
    "GroundingConfig",
    "GroundingParams",
    "NEGATIVE_WORDS",
    "TARGET_WORDS",
    "TEMPLATES",
    "TargetEmbeddings",
    "VIT_CONFIGS",
    "ViTConfig",
    "clamped_logit_scale",
    "confidence_map",
    "confidence_maps",
    "denoise",
    "embed_words",
    "encode_frames",
    "encode_image",
    "encode_text",
    "encode_video",
    "extract_target",
    "init_grounding",
    "load_pretrained",
    "oracle_confidence_map",
    "read_manifest",
    "target_class_ids",
    "target_embeddings",
    "task_confidence_maps",
    "text_embedding",
    "tokenize",
]
