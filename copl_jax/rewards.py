"""Intrinsic rewards of the paper, each jittable and usable on its own.

- ``gaussian_kernel`` and ``focal_reward``: the focal reward ``mean(map * kernel)`` on a confidence map, large when
  the target is big and central; ``focal_variant`` gives the ablations Focal[raw], Focal[delta] and w/o kernel.
- ``clip_reward``: MineCLIP's reward from a softmax over the task prompt and negative prompts.
- ``NoveltyState`` / ``novelty_reward``: ND_CLIP-style novelty, a predictor's error over a running std.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

FOCAL_COEF = 5.0  # lambda of the paper
FOCAL_VARIANTS = ("focal", "focal_raw", "focal_delta", "focal_nokernel")


def gaussian_kernel(height: int, width: int, sigma: tuple[float, float] | None = None) -> chex.Array:
    """float32[height, width]: exp(-(i-mu1)^2/(2 s1^2) - (j-mu2)^2/(2 s2^2)) around the grid centre, max 1.

    ``sigma`` defaults to (height / 3, width / 3), the paper's choice (ablations: /5 and /2)."""
    if height < 1 or width < 1:
        raise ValueError(f"kernel size {height} x {width}; accepted: both >= 1")
    s1, s2 = sigma if sigma is not None else (height / 3.0, width / 3.0)
    if s1 <= 0 or s2 <= 0:
        raise ValueError(f"sigma={sigma}; accepted: two positive numbers")
    # NumPy, then one transfer: the shapes are static, and eager jnp ops compile one program each (0.7 s cold)
    i = np.arange(height, dtype=np.float32)[:, None]
    j = np.arange(width, dtype=np.float32)[None, :]
    mu1, mu2 = (height - 1) / 2.0, (width - 1) / 2.0
    k = np.exp(-((i - mu1) ** 2) / (2 * s1 ** 2) - ((j - mu2) ** 2) / (2 * s2 ** 2)).astype(np.float32)
    return jax.device_put(k / k.max())


def focal_reward(confidence_map: chex.Array, kernel: chex.Array) -> chex.Array:
    """mean(confidence_map * kernel) over the last two axes: float[...]."""
    # static shape and dtype checks: they run once at trace time and leave the computed numbers alone
    for name, x in (("confidence_map", confidence_map), ("kernel", kernel)):
        if not hasattr(x, "shape") or np.dtype(getattr(x, "dtype", object)).kind not in "biuf":
            raise TypeError(f"focal_reward: {name} is {type(x).__name__} {getattr(x, 'dtype', '')}; accepted: a "
                            f"JAX or NumPy array of floats (or ints, bools)")
    if kernel.ndim != 2 or confidence_map.ndim < 2 or tuple(confidence_map.shape[-2:]) != tuple(kernel.shape):
        raise ValueError(f"focal_reward: confidence_map {tuple(confidence_map.shape)} and kernel "
                         f"{tuple(kernel.shape)} do not fit; accepted: a map [..., Hp, Wp] and a kernel [Hp, Wp]")
    return jnp.mean(confidence_map * kernel, axis=(-2, -1))


def focal_variant(variant: str, raw_map: chex.Array, denoised_map: chex.Array, kernel: chex.Array,
                  previous_focal: chex.Array) -> tuple[chex.Array, chex.Array]:
    """(reward, focal value to carry to the next step) of one of ``FOCAL_VARIANTS``.

    focal: on the denoised map; focal_raw: on the raw map; focal_delta: the change of the focal value since the
    previous step (carry it, 0 at episode start); focal_nokernel: a kernel of ones."""
    if variant not in FOCAL_VARIANTS:
        raise ValueError(f"unknown focal variant {variant!r}; accepted: {', '.join(FOCAL_VARIANTS)}")
    if variant == "focal_raw":
        value = focal_reward(raw_map, kernel)
    elif variant == "focal_nokernel":
        value = focal_reward(denoised_map, jnp.ones_like(kernel))
    else:
        value = focal_reward(denoised_map, kernel)
    reward = value - previous_focal if variant == "focal_delta" else value
    return reward, value


def clip_reward(video_emb: chex.Array, prompt_embs: chex.Array, logit_scale: chex.Array) -> chex.Array:
    """MineCLIP reward max(p_goal - 1/K, 0): softmax over K prompts (goal first) of scaled cosine similarities.

    video_emb: float[..., D]; prompt_embs: float[K, D], row 0 the task prompt."""
    v = video_emb / jnp.linalg.norm(video_emb, axis=-1, keepdims=True)
    p = prompt_embs / jnp.linalg.norm(prompt_embs, axis=-1, keepdims=True)
    logits = jnp.exp(logit_scale) * v @ p.T
    probs = jnp.exp(logits - logits.max(-1, keepdims=True))
    probs = probs / probs.sum(-1, keepdims=True)
    return jnp.maximum(probs[..., 0] - 1.0 / prompt_embs.shape[0], 0.0)


@struct.dataclass
class RunningMoments:
    """Running mean and variance (parallel Welford), for normalising the novelty error."""

    mean: chex.Array
    var: chex.Array
    count: chex.Array

    @classmethod
    def create(cls) -> RunningMoments:
        return cls(jnp.float32(0.0), jnp.float32(1.0), jnp.float32(1e-4))

    def update(self, x: chex.Array) -> RunningMoments:
        batch_mean, batch_var, n = jnp.mean(x), jnp.var(x), jnp.float32(x.size)
        delta = batch_mean - self.mean
        total = self.count + n
        mean = self.mean + delta * n / total
        m2 = self.var * self.count + batch_var * n + delta ** 2 * self.count * n / total
        return RunningMoments(mean, m2 / total, total)


def novelty_reward(prediction: chex.Array, target_emb: chex.Array, moments: RunningMoments
                   ) -> tuple[chex.Array, RunningMoments]:
    """ND_CLIP novelty: the predictor's L2 error on the frozen image embedding over the running std of that error.

    Returns (reward float[...], updated moments); the caller scales it by 0.3 and trains the predictor on the
    same error."""
    error = jnp.linalg.norm(prediction - target_emb, axis=-1)
    moments = moments.update(error)
    return error / jnp.sqrt(moments.var + 1e-8), moments
