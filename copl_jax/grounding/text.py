"""The text tower: a small causal transformer in CLIP's layout.

Token and learned position embeddings, pre-LN causal blocks, a final LayerNorm, the features at the ``<eos>``
token, and a projection to the joint embedding D. Causal attention means padding after ``<eos>`` never changes the
pooled feature, so no padding mask is needed.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

from copl_jax.grounding.layers import EMBEDDING_INIT, LAYER_NORM_EPS, EncoderBlock
from copl_jax.grounding.tokenizer import CONTEXT_LENGTH, EOS_ID, VOCAB_SIZE


@dataclasses.dataclass(frozen=True)
class TextConfig:
    vocab_size: int = VOCAB_SIZE
    context_length: int = CONTEXT_LENGTH
    width: int = 128
    depth: int = 3
    heads: int = 4
    mlp_ratio: int = 4
    embed_dim: int = 64  # D, the joint image-text embedding

    def __post_init__(self):
        if self.width % self.heads:
            raise ValueError(f"text width {self.width} is not divisible by heads={self.heads}")


class TextTransformer(nn.Module):
    """tokens int32[..., L] -> (text_emb float[..., D], out) with ``out["tokens"]`` float[..., L, width] after
    ``ln_final`` and ``out["pooled"]`` float[..., width] at ``<eos>``."""

    config: TextConfig

    @nn.compact
    def __call__(self, tokens: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        cfg = self.config
        if tokens.shape[-1] != cfg.context_length:
            raise ValueError(f"text tower expects tokens[..., {cfg.context_length}], got {tokens.shape}")
        lead = tokens.shape[:-1]
        tokens = tokens.reshape(-1, cfg.context_length)
        x = nn.Embed(cfg.vocab_size, cfg.width, embedding_init=EMBEDDING_INIT, name="token_embedding")(tokens)
        x = x + self.param("pos_embedding", EMBEDDING_INIT, (cfg.context_length, cfg.width))
        for i in range(cfg.depth):
            x = EncoderBlock(cfg.width, cfg.heads, cfg.mlp_ratio, name=f"block{i}")(x, is_causal=True)
        x = nn.LayerNorm(epsilon=LAYER_NORM_EPS, name="ln_final")(x)
        # The first <eos> of each sequence (tokenize always writes one); position 0 if a caller's tokens have none.
        eos = jnp.argmax(tokens == EOS_ID, axis=-1)
        pooled = jnp.take_along_axis(x, eos[:, None, None], axis=1)[:, 0]
        emb = nn.Dense(cfg.embed_dim, use_bias=False, kernel_init=nn.initializers.normal(cfg.width**-0.5),
                       name="proj")(pooled)
        out = {"tokens": x.reshape(*lead, cfg.context_length, cfg.width), "pooled": pooled.reshape(*lead, cfg.width)}
        return emb.reshape(*lead, cfg.embed_dim), out


@struct.dataclass
class TextParams:
    """The text tower's weights with its (static) config."""

    config: TextConfig = struct.field(pytree_node=False)
    weights: Any


def init_text(key: jax.Array, config: TextConfig = TextConfig()) -> TextParams:
    dummy = jnp.zeros((1, config.context_length), jnp.int32)
    return TextParams(config, jax.jit(TextTransformer(config).init)(key, dummy)["params"])


def encode_text(params: TextParams, tokens: jax.Array) -> jax.Array:
    """tokens int32[..., L] (from ``tokenizer.tokenize``) -> text embedding float[..., D] (not normalised)."""
    return TextTransformer(params.config).apply({"params": params.weights}, tokens)[0]
