"""Transformer pieces shared by the image, temporal and text towers.

Every block is pre-LayerNorm (CLIP's and MineCLIP's layout). The attention module keeps its q, k, v and output
projections as separate named layers because MaskCLIP's dense readout uses the value and output projections alone.
"""

from __future__ import annotations

from typing import Literal

import flax.linen as nn
import jax
import jax.numpy as jnp

LAYER_NORM_EPS = 1e-6  # flax's default, named so the tests' numpy references use the same value
EMBEDDING_INIT = nn.initializers.normal(stddev=0.02)  # CLIP's init for token, class and position embeddings

FeedForward = Literal["gelu", "swiglu"]


class MultiHeadAttention(nn.Module):
    """Attention with separate ``q_proj``, ``k_proj``, ``v_proj`` (width -> heads x head_dim) and ``out_proj``.

    Sequences are ``[B, T, width]``; the heavy lifting is ``jax.nn.dot_product_attention`` (about twice as fast as
    einsum + softmax on this project's CPU, see shared/REFERENCE.md "Probes on this machine").
    """

    width: int
    heads: int

    def setup(self):
        if self.width % self.heads:
            raise ValueError(f"attention width {self.width} is not divisible by heads={self.heads}")
        head_dim = self.width // self.heads
        self.q_proj = nn.DenseGeneral((self.heads, head_dim), name="q_proj")
        self.k_proj = nn.DenseGeneral((self.heads, head_dim), name="k_proj")
        self.v_proj = nn.DenseGeneral((self.heads, head_dim), name="v_proj")
        self.out_proj = nn.DenseGeneral(self.width, axis=(-2, -1), name="out_proj")

    def __call__(self, x: jax.Array, is_causal: bool = False) -> jax.Array:
        """x: float[B, T, width] -> float[B, T, width], every token attending to every (earlier) token."""
        mixed = jax.nn.dot_product_attention(self.q_proj(x), self.k_proj(x), self.v_proj(x), is_causal=is_causal)
        return self.out_proj(mixed)

    def values(self, x: jax.Array) -> jax.Array:
        """x: float[B, T, width] -> float[B, T, heads, head_dim]: the value embedding of every token."""
        return self.v_proj(x)

    def first_token_attention(self, x: jax.Array, values: jax.Array) -> jax.Array:
        """The first token's attention only: its query over all keys. x: [B, T, width] -> [B, 1, heads, head_dim].

        ``values`` are ``self.values(x)``, passed in so the caller computes them once for every token."""
        return jax.nn.dot_product_attention(self.q_proj(x[:, :1]), self.k_proj(x), values)

    def output(self, mixed: jax.Array) -> jax.Array:
        """float[B, T, heads, head_dim] -> float[B, T, width]: the output projection."""
        return self.out_proj(mixed)


class Mlp(nn.Module):
    """Position-wise feed-forward: ``fc_in`` -> GELU (CLIP) or SwiGLU (MineCLIP's temporal model) -> ``fc_out``."""

    width: int
    hidden: int
    feed_forward: FeedForward = "gelu"

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        """x: float[..., width] -> float[..., width]."""
        if self.feed_forward == "gelu":
            h = nn.gelu(nn.Dense(self.hidden, name="fc_in")(x))
        elif self.feed_forward == "swiglu":
            value, gate = jnp.split(nn.Dense(2 * self.hidden, name="fc_in")(x), 2, axis=-1)
            h = value * nn.silu(gate)
        else:
            raise ValueError(f"unknown feed_forward {self.feed_forward!r}; accepted: 'gelu', 'swiglu'")
        return nn.Dense(self.width, name="fc_out")(h)


class EncoderBlock(nn.Module):
    """Pre-LN transformer block: ``x + attn(ln_1(x))``, then ``+ mlp(ln_2(.))``, with two extra read-outs."""

    width: int
    heads: int
    mlp_ratio: int = 4
    feed_forward: FeedForward = "gelu"

    def setup(self):
        self.ln_1 = nn.LayerNorm(epsilon=LAYER_NORM_EPS, name="ln_1")
        self.attn = MultiHeadAttention(self.width, self.heads, name="attn")
        self.ln_2 = nn.LayerNorm(epsilon=LAYER_NORM_EPS, name="ln_2")
        self.mlp = Mlp(self.width, self.mlp_ratio * self.width, self.feed_forward, name="mlp")

    def __call__(self, x: jax.Array, is_causal: bool = False) -> jax.Array:
        """x: float[B, T, width] -> float[B, T, width]."""
        x = x + self.attn(self.ln_1(x), is_causal=is_causal)
        return x + self.mlp(self.ln_2(x))

    def value_path(self, x: jax.Array) -> jax.Array:
        """The block with attention replaced by each token's own value: ``x + out_proj(v_proj(ln_1(x)))``, then the
        MLP. x: float[..., T, width] -> same; tokens do not mix.

        It is what attention over a single token computes, and MaskCLIP's dense path for patch tokens."""
        x = x + self.attn.output(self.attn.values(self.ln_1(x)))
        return x + self.mlp(self.ln_2(x))

    def maskclip(self, x: jax.Array) -> jax.Array:
        """x: float[B, 1 + P, width] -> same. Token 0 (CLS) runs normal attention over all tokens; the P patch tokens
        take ``value_path``. One pass: ``ln_1`` and the values are computed once and shared by both."""
        h = self.ln_1(x)
        values = self.attn.values(h)
        cls_mixed = self.attn.first_token_attention(h, values)
        # Patches keep their own value instead of an attention mix: q and k are never used for them.
        mixed = jnp.concatenate([cls_mixed, values[:, 1:]], axis=1)
        x = x + self.attn.output(mixed)
        return x + self.mlp(self.ln_2(x))
