"""Stage plumbing shared by every pass: the per-pixel record codes and the barrier that computes a stage once.

XLA:CPU fuses an expensive elementwise producer into *each* of its consumers and recomputes it there, so every
stage computes one bit-packed uint32 per pixel inside a loop whose trip count XLA cannot infer: a fusion boundary
it keeps (``_materialize``).
"""

from __future__ import annotations

import chex
import jax.numpy as jnp
from jax import lax


def _materialize(fn, token: chex.Array, shape: tuple[int, ...]):
    """``fn()``, a uint32 array of ``shape``, computed exactly once into a buffer. ``token`` is any finite traced
    float (the trip count is 1). The caller states the shape: finding it with ``jax.eval_shape(fn)`` traced every
    stage twice, and ``lax.optimization_barrier`` instead of the loop is no fusion boundary here."""
    init = jnp.zeros(shape, jnp.uint32)
    trips = 1 + (token > jnp.float32(3e38)).astype(jnp.int32)
    return lax.fori_loop(0, trips, lambda _, __: fn(), init)


_T_NONE = 0xFFFF  # 16-bit distance code for "nothing within the view distance"


def _pack_t(t: chex.Array, view: float) -> chex.Array:
    """Distance in [0, view] -> 16-bit code (resolution view / 65534, ~4e-4 blocks at 24); beyond -> _T_NONE."""
    q = jnp.clip(jnp.round(t * ((_T_NONE - 1) / view)), 0, _T_NONE - 1).astype(jnp.uint32)
    return jnp.where(t <= view, q, jnp.uint32(_T_NONE))


def _unpack_t(code: chex.Array, view: float) -> chex.Array:
    q = code & jnp.uint32(0xFFFF)
    return jnp.where(q == _T_NONE, jnp.inf, q.astype(jnp.float32) * (view / (_T_NONE - 1)))


def _field(code: chex.Array, shift: int, bits: int) -> chex.Array:
    return ((code >> shift) & jnp.uint32((1 << bits) - 1)).astype(jnp.int32)


def _safe_inv(x: chex.Array) -> chex.Array:
    return 1.0 / jnp.where(jnp.abs(x) < 1e-7, jnp.where(x < 0, -1e-7, 1e-7), x)


def _unpack_rgb(word: chex.Array):
    return [((word >> (8 * ch)) & jnp.uint32(255)).astype(jnp.float32) * (1.0 / 255.0) for ch in range(3)]
