"""All of a tick's random numbers from one generator call.

Every ``jax.random`` call (each ``split`` too) inlines a whole threefry hash into the XLA program, and XLA:CPU
compiles each of those into kernels of its own, so many small draws make many kernels. Drawing one flat block of
uniforms and carving it gives the same distributions from a single hash.
"""

from __future__ import annotations

import itertools
import math

import chex
import jax
import jax.numpy as jnp


def uniforms(key: chex.PRNGKey, *shapes: tuple[int, ...]) -> list[chex.Array]:
    """Independent U[0, 1) float32 arrays of the given shapes, from one ``jax.random.uniform`` call."""
    sizes = [math.prod(s) for s in shapes]
    pieces = jnp.split(jax.random.uniform(key, (sum(sizes),)), list(itertools.accumulate(sizes))[:-1])
    return [piece.reshape(shape) for piece, shape in zip(pieces, shapes)]


def scaled(u: chex.Array, low, high) -> chex.Array:
    """U[low, high) from U[0, 1)."""
    return low + u * (high - low)


def integers(u: chex.Array, low, high) -> chex.Array:
    """int32 uniform on {low, ..., high - 1} from U[0, 1) (``high`` may be a traced array). For small ranges (task,
    pool world, spawn column): float32's 24 bits leave ranges beyond ~2^16 visibly uneven."""
    n = jnp.asarray(high) - low
    return low + jnp.minimum(jnp.floor(u * n).astype(jnp.int32), n - 1)
