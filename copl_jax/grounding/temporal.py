"""MineCLIP's "attn" temporal model: a small transformer that pools a clip of frame embeddings into one.

As in MineCLIP (pool type ``attn.d2.nh8.glusw``): learned absolute positions, pre-LN blocks with SwiGLU
feed-forward, a final LayerNorm and the mean over time. Width is the joint embedding D.

Patch embeddings reach the video-embedding space the paper's way: each one passes the model alone, as a sequence of
length 1. Attention over one token is that token's value followed by the output projection, so
``temporal_single`` computes exactly that with no attention at all; it equals ``encode_clip`` on ``emb[..., None, :]``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

from copl_jax.grounding.layers import EMBEDDING_INIT, LAYER_NORM_EPS, EncoderBlock


@dataclasses.dataclass(frozen=True)
class TemporalConfig:
    embed_dim: int = 64  # D: input, width and output
    depth: int = 2
    heads: int = 2  # MineCLIP: 8 heads at D = 512, i.e. 64 per head; here 2 x 32 at D = 64
    max_frames: int = 16  # MineCLIP's window
    mlp_ratio: int = 4

    def __post_init__(self):
        if self.embed_dim % self.heads:
            raise ValueError(f"temporal width {self.embed_dim} is not divisible by heads={self.heads}")


class TemporalTransformer(nn.Module):
    config: TemporalConfig

    def setup(self):
        cfg = self.config
        self.pos_embedding = self.param("pos_embedding", EMBEDDING_INIT, (cfg.max_frames, cfg.embed_dim))
        self.blocks = [EncoderBlock(cfg.embed_dim, cfg.heads, cfg.mlp_ratio, "swiglu", name=f"block{i}")
                       for i in range(cfg.depth)]
        self.ln_final = nn.LayerNorm(epsilon=LAYER_NORM_EPS, name="ln_final")

    def __call__(self, frame_embs: jax.Array) -> jax.Array:
        """frame_embs: float[..., T, D] with T <= max_frames -> float[..., D]."""
        t, d = frame_embs.shape[-2:]
        if t > self.config.max_frames:
            raise ValueError(f"clip of {t} frames is longer than max_frames={self.config.max_frames}")
        lead = frame_embs.shape[:-2]
        x = frame_embs.reshape(-1, t, d) + self.pos_embedding[:t]
        for block in self.blocks:
            x = block(x)
        return self.ln_final(x).mean(axis=-2).reshape(*lead, d)

    def single(self, emb: jax.Array) -> jax.Array:
        """emb: float[..., D] -> float[..., D], each embedding a clip of one frame (attention = value + out proj)."""
        x = emb + self.pos_embedding[0]
        for block in self.blocks:
            x = block.value_path(x)
        return self.ln_final(x)


@struct.dataclass
class TemporalParams:
    """The temporal model's weights with its (static) config."""

    config: TemporalConfig = struct.field(pytree_node=False)
    weights: Any


def init_temporal(key: jax.Array, config: TemporalConfig = TemporalConfig()) -> TemporalParams:
    dummy = jnp.zeros((1, config.max_frames, config.embed_dim), jnp.float32)
    return TemporalParams(config, jax.jit(TemporalTransformer(config).init)(key, dummy)["params"])


def encode_clip(params: TemporalParams, frame_embs: jax.Array) -> jax.Array:
    """frame_embs: float[..., T, D] (T <= max_frames, 16 in MineCLIP) -> video embedding float[..., D]."""
    return TemporalTransformer(params.config).apply({"params": params.weights}, frame_embs)


def temporal_single(params: TemporalParams, emb: jax.Array) -> jax.Array:
    """emb: float[..., D] -> float[..., D]: every embedding (e.g. every patch) as its own length-1 clip."""
    return TemporalTransformer(params.config).apply({"params": params.weights}, emb,
                                                    method=TemporalTransformer.single)
