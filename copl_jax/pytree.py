"""Pytree helpers shared by the world and the trainer."""

from __future__ import annotations

from typing import Any

import chex
import jax
import jax.numpy as jnp


def tree_select(pred: chex.Array, on_true: Any, on_false: Any) -> Any:
    """Leaf by leaf, ``on_true`` where ``pred`` holds, else ``on_false``. ``pred`` is bool[B] (or a scalar) over
    the leaves' leading axes: one flag per env of a batch, broadcast over each leaf's other axes."""
    return jax.tree.map(lambda a, b: jnp.where(pred.reshape(pred.shape + (1,) * (a.ndim - pred.ndim)), a, b),
                        on_true, on_false)
