"""The image tower: a small CLIP-style ViT whose last block also gives MaskCLIP's dense patch embeddings.

One forward pass yields both outputs. All blocks but the last run as usual. In the last block the CLS token
runs normal attention (so the image embedding is exactly a plain ViT's), while every patch token takes the value
path ``v = x + out_proj(v_proj(ln_1(x))); v = v + mlp(ln_2(v))``: no q or k, so patches do not mix there. Patch
tokens then get the same final LayerNorm and projection as CLS, which puts them in the image embedding's space.
Pretraining can therefore apply a CLIP loss to ``image_emb`` and a patch-level (multiple-instance) loss to
``patch_emb`` from the same pass.

    params = init_vit(key, VIT_CONFIGS["40x64/p4"])
    image_emb, patch_emb = encode_image(params, rgb)   # rgb uint8[..., 40, 64, 3]
    # image_emb float[..., D], patch_emb float[..., 10, 16, D]
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

from copl_jax.grounding.layers import EMBEDDING_INIT, LAYER_NORM_EPS, EncoderBlock

# MineCLIP's per-channel statistics of Minecraft frames (0-1 scale): a better start than ImageNet's for a blocky,
# saturated world; a pretraining run may measure this world's own and put them in the config.
MINECLIP_PIXEL_MEAN = (0.3331, 0.3245, 0.3051)
MINECLIP_PIXEL_STD = (0.2439, 0.2493, 0.2873)


@dataclasses.dataclass(frozen=True)
class ViTConfig:
    image_hw: tuple[int, int] = (40, 64)  # input height, width in pixels
    patch: int = 4  # square patch side in pixels; the grid is image_hw // patch
    width: int = 96  # token width
    depth: int = 3  # transformer blocks; the last one is the MaskCLIP block
    heads: int = 4
    mlp_ratio: int = 4  # MLP hidden = mlp_ratio * width
    embed_dim: int = 64  # D, the joint image-text embedding (see docs/grounding.md for why 64)
    pixel_mean: tuple[float, float, float] = MINECLIP_PIXEL_MEAN
    pixel_std: tuple[float, float, float] = MINECLIP_PIXEL_STD

    def __post_init__(self):
        h, w = self.image_hw
        if h % self.patch or w % self.patch:
            raise ValueError(f"image {h}x{w} is not divisible into {self.patch}-pixel patches")
        if self.width % self.heads:
            raise ValueError(f"ViT width {self.width} is not divisible by heads={self.heads}")
        if self.depth < 1:
            raise ValueError(f"ViT depth must be at least 1 (the MaskCLIP block), got {self.depth}")

    @property
    def grid(self) -> tuple[int, int]:
        """(Hp, Wp): the patch grid, i.e. the confidence map's shape."""
        return self.image_hw[0] // self.patch, self.image_hw[1] // self.patch

    @property
    def num_patches(self) -> int:
        return self.grid[0] * self.grid[1]


# Named sizes. Both "/p4" at 40x64 and "/p8" at 80x128 give the paper's 10 x 16 map; "40x64/p8" is the cheap 5 x 8
# grid (4-8x fewer FLOPs, docs/grounding.md has the measurements).
VIT_CONFIGS: dict[str, ViTConfig] = {
    "40x64/p4": ViTConfig(image_hw=(40, 64), patch=4, width=96, depth=3, heads=4),
    "40x64/p8": ViTConfig(image_hw=(40, 64), patch=8, width=96, depth=3, heads=4),
    "80x128/p8": ViTConfig(image_hw=(80, 128), patch=8, width=128, depth=4, heads=4),
}
DEFAULT_VIT = VIT_CONFIGS["40x64/p4"]


class ViT(nn.Module):
    """rgb uint8[..., H, W, 3] -> (image_emb float[..., D], out), big_vision style.

    ``out`` names the intermediates (unused ones cost nothing under jit): ``embedded`` (tokens after position
    embedding and ``ln_pre``, float[..., 1 + P, width]), ``block{i}`` (each block's output tokens; the last is the
    MaskCLIP block), ``normed`` (after ``ln_post``), ``image_emb`` float[..., D], ``patch_emb`` float[..., Hp, Wp, D].
    Token 0 is CLS; patches follow in row-major grid order.
    """

    config: ViTConfig

    @nn.compact
    def __call__(self, rgb: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
        cfg = self.config
        if tuple(rgb.shape[-3:]) != (*cfg.image_hw, 3):
            raise ValueError(f"ViT expects rgb[..., {cfg.image_hw[0]}, {cfg.image_hw[1]}, 3], got {rgb.shape}")
        lead = rgb.shape[:-3]
        x = self._normalise(rgb.reshape(-1, *rgb.shape[-3:]))
        out: dict[str, jax.Array] = {}

        tokens = nn.Dense(cfg.width, name="patch_embedding")(_patchify(x, cfg.patch))  # [B, P, width]
        cls = self.param("cls", EMBEDDING_INIT, (1, 1, cfg.width))
        tokens = jnp.concatenate([jnp.broadcast_to(cls, (tokens.shape[0], 1, cfg.width)), tokens], axis=1)
        tokens = tokens + self.param("pos_embedding", EMBEDDING_INIT, (1, 1 + cfg.num_patches, cfg.width))
        tokens = nn.LayerNorm(epsilon=LAYER_NORM_EPS, name="ln_pre")(tokens)
        out["embedded"] = tokens

        for i in range(cfg.depth):
            block = EncoderBlock(cfg.width, cfg.heads, cfg.mlp_ratio, name=f"block{i}")
            tokens = block.maskclip(tokens) if i == cfg.depth - 1 else block(tokens)
            out[f"block{i}"] = tokens

        tokens = nn.LayerNorm(epsilon=LAYER_NORM_EPS, name="ln_post")(tokens)
        out["normed"] = tokens
        emb = nn.Dense(cfg.embed_dim, use_bias=False, kernel_init=nn.initializers.normal(cfg.width**-0.5),
                       name="proj")(tokens)
        out["image_emb"] = image_emb = emb[:, 0].reshape(*lead, cfg.embed_dim)
        out["patch_emb"] = emb[:, 1:].reshape(*lead, *cfg.grid, cfg.embed_dim)
        return image_emb, out

    def _normalise(self, rgb: jax.Array) -> jax.Array:
        """uint8 (or float in 0..255) -> float32 standardised per channel."""
        mean = jnp.asarray(self.config.pixel_mean, jnp.float32)
        std = jnp.asarray(self.config.pixel_std, jnp.float32)
        return (rgb.astype(jnp.float32) / 255.0 - mean) / std


def _patchify(x: jax.Array, patch: int) -> jax.Array:
    """float[B, H, W, C] -> float[B, (H/p)(W/p), p*p*C], row-major over the grid (a stride-p conv as one matmul)."""
    b, h, w, c = x.shape
    x = x.reshape(b, h // patch, patch, w // patch, patch, c).transpose(0, 1, 3, 2, 4, 5)
    return x.reshape(b, (h // patch) * (w // patch), patch * patch * c)


@struct.dataclass
class ViTParams:
    """A ViT's weights together with its (static) config, so the pure functions below need nothing else."""

    config: ViTConfig = struct.field(pytree_node=False)
    weights: Any  # the flax ``params`` collection of ViT(config)


def init_vit(key: jax.Array, config: ViTConfig = DEFAULT_VIT) -> ViTParams:
    """Fresh weights for ``config``."""
    dummy = jnp.zeros((1, *config.image_hw, 3), jnp.uint8)
    return ViTParams(config, jax.jit(ViT(config).init)(key, dummy)["params"])  # jitted: eager init is ~10x slower


def coarsen_patches(params: ViTParams, patch: int) -> ViTParams:
    """The same tower on ``patch``-pixel patches, an integer multiple of its own: a warm start for a coarser grid.

    Each coarse patch's embedding starts as the mean of the embeddings of the fine patches it covers (the fine
    kernel tiled over the coarse patch, divided by their number), and each coarse position embedding as the mean of
    the fine ones it covers; CLS, the blocks and the projection are kept. Pretraining must still adapt the blocks to
    tokens that average several fine patches; this only spares it from learning the pixels again."""
    cfg = params.config
    if patch % cfg.patch or patch < cfg.patch:
        raise ValueError(f"patch={patch}: must be a multiple of the tower's own patch size {cfg.patch}")
    new = dataclasses.replace(cfg, patch=patch)  # checks that the image divides into the new patches
    r = patch // cfg.patch
    w = dict(params.weights)
    embed = dict(w["patch_embedding"])
    kernel = embed["kernel"].reshape(cfg.patch, cfg.patch, 3, cfg.width)
    # coarse pixel (y, x) lies at (y mod p, x mod p) of its fine patch
    tiled = jnp.tile(kernel, (r, r, 1, 1)) / (r * r)
    embed["kernel"] = tiled.reshape(patch * patch * 3, cfg.width)
    w["patch_embedding"] = embed
    nh, nw = new.grid
    pos = w["pos_embedding"]
    grid_pos = pos[:, 1:].reshape(1, nh, r, nw, r, cfg.width).mean((2, 4)).reshape(1, nh * nw, cfg.width)
    w["pos_embedding"] = jnp.concatenate([pos[:, :1], grid_pos], axis=1)
    return ViTParams(new, w)


def encode_image_with_intermediates(params: ViTParams, rgb: jax.Array) -> tuple[jax.Array, dict[str, jax.Array]]:
    """rgb uint8[..., H, W, 3] -> (image_emb float[..., D], out): see ``ViT`` for the names in ``out``."""
    return ViT(params.config).apply({"params": params.weights}, rgb)


def encode_image(params: ViTParams, rgb: jax.Array) -> tuple[jax.Array, jax.Array]:
    """rgb uint8[..., H, W, 3] -> (image_emb float[..., D], patch_emb float[..., Hp, Wp, D]), one forward pass.

    ``image_emb`` is the CLS token's (a plain ViT's output); ``patch_emb`` is MaskCLIP's value-path readout."""
    image_emb, out = encode_image_with_intermediates(params, rgb)
    return image_emb, out["patch_emb"]
