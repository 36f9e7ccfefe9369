"""The pinhole camera at the agent's eyes, with Minecraft's yaw/pitch conventions, and its rays."""

from __future__ import annotations

import math
from typing import NamedTuple

import chex
import jax.numpy as jnp
import numpy as np
from jax import lax


class Camera(NamedTuple):
    eye: chex.Array  # float32[3]
    forward: chex.Array  # float32[3]
    right: chex.Array  # float32[3]
    up: chex.Array  # float32[3]
    tan_half_v: float  # tan(vertical_fov / 2)
    aspect: float  # width / height
    height: int
    width: int


def camera(eye, yaw, pitch, image_height: int, image_width: int, vertical_fov: float) -> Camera:
    """Pinhole camera at ``eye`` (float[3]) looking along Minecraft's (yaw, pitch) in degrees."""
    y, p = jnp.deg2rad(jnp.asarray(yaw, jnp.float32)), jnp.deg2rad(jnp.asarray(pitch, jnp.float32))
    forward = jnp.stack([-jnp.sin(y) * jnp.cos(p), -jnp.sin(p), jnp.cos(y) * jnp.cos(p)])
    right = jnp.stack([-jnp.cos(y), jnp.zeros_like(y), -jnp.sin(y)])
    up = jnp.cross(right, forward)
    return Camera(
        jnp.asarray(eye, jnp.float32),
        forward,
        right,
        up,
        math.tan(math.radians(vertical_fov) / 2),
        image_width / image_height,
        image_height,
        image_width,
    )


def camera_rays(cam: Camera) -> chex.Array:
    """float32[H, W, 3] unit ray directions through the pixel centres (row 0 at the top, column 0 at the left)."""
    v = (1.0 - 2.0 * (np.arange(cam.height, dtype=np.float32) + 0.5) / cam.height) * cam.tan_half_v
    u = (2.0 * (np.arange(cam.width, dtype=np.float32) + 0.5) / cam.width - 1.0) * cam.tan_half_v * cam.aspect
    d = cam.forward + u[None, :, None] * cam.right + v[:, None, None] * cam.up
    return d * lax.rsqrt(jnp.sum(d * d, axis=-1, keepdims=True))


def project_points(cam: Camera, points: chex.Array) -> tuple[chex.Array, chex.Array, chex.Array]:
    """Continuous pixel coordinates of world points float[..., 3]: (row, col, depth along the view axis).

    Pixel (i, j) has its centre at (row, col) = (i, j); points behind the eye get depth <= 0 and meaningless rows.
    """
    rel = points - cam.eye
    depth = rel @ cam.forward
    z = jnp.where(jnp.abs(depth) < 1e-6, 1e-6, depth)
    col = ((rel @ cam.right) / z / (cam.tan_half_v * cam.aspect) + 1.0) * cam.width / 2 - 0.5
    row = (1.0 - (rel @ cam.up) / z / cam.tan_half_v) * cam.height / 2 - 0.5
    return row, col, depth


def _rays(cam: Camera, shape=None):
    """Unit ray directions as three float32[H, W] arrays (reshaped to ``shape`` if given)."""
    d = camera_rays(cam)
    comps = (d[..., 0], d[..., 1], d[..., 2])
    return comps if shape is None else tuple(c.reshape(shape) for c in comps)
