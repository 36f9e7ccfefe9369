"""Rewards against hand-computed values."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from copl_jax.rewards import (
    RunningMoments,
    clip_reward,
    focal_reward,
    focal_variant,
    gaussian_kernel,
    novelty_reward,
)


def test_kernel_hand_values():
    k = np.asarray(gaussian_kernel(3, 3))
    # centre 1; edge-centre exp(-1 / (2 * 1^2)); corner exp(-1)
    assert k[1, 1] == pytest.approx(1.0)
    assert k[0, 1] == pytest.approx(np.exp(-0.5), rel=1e-6)
    assert k[0, 0] == pytest.approx(np.exp(-1.0), rel=1e-6)
    k = np.asarray(gaussian_kernel(10, 16))
    assert k.shape == (10, 16) and k.max() == pytest.approx(1.0)
    assert np.allclose(k, k[::-1]) and np.allclose(k, k[:, ::-1])  # symmetric about the centre
    i, j = 0, 0
    mu1, mu2, s1, s2 = 4.5, 7.5, 10 / 3, 16 / 3
    raw = np.exp(-(i - mu1) ** 2 / (2 * s1 ** 2) - (j - mu2) ** 2 / (2 * s2 ** 2))
    peak = np.exp(-0.25 / (2 * s1 ** 2) - 0.25 / (2 * s2 ** 2))
    assert k[0, 0] == pytest.approx(raw / peak, rel=1e-5)


def test_kernel_sigma_and_errors():
    wide = np.asarray(gaussian_kernel(10, 16, sigma=(5.0, 8.0)))
    narrow = np.asarray(gaussian_kernel(10, 16, sigma=(2.0, 3.2)))
    assert wide[0, 0] > narrow[0, 0]
    with pytest.raises(ValueError, match="sigma"):
        gaussian_kernel(4, 4, sigma=(0.0, 1.0))
    with pytest.raises(ValueError, match="kernel size"):
        gaussian_kernel(0, 4)


def test_focal_reward_hand_values():
    kernel = gaussian_kernel(3, 3)
    centre = jnp.zeros((3, 3)).at[1, 1].set(1.0)
    corner = jnp.zeros((3, 3)).at[0, 0].set(1.0)
    assert float(focal_reward(centre, kernel)) == pytest.approx(1 / 9)
    assert float(focal_reward(corner, kernel)) == pytest.approx(np.exp(-1.0) / 9, rel=1e-6)
    full = jnp.ones((3, 3))
    assert float(focal_reward(full, kernel)) == pytest.approx(float(kernel.mean()))
    batch = jnp.stack([centre, corner])
    assert focal_reward(batch, kernel).shape == (2,)


def test_focal_variants():
    kernel = gaussian_kernel(3, 3)
    raw = jnp.full((3, 3), 0.3)
    denoised = jnp.zeros((3, 3)).at[1, 1].set(1.0)
    r, v = focal_variant("focal", raw, denoised, kernel, jnp.float32(0.0))
    assert float(r) == pytest.approx(1 / 9) and float(v) == pytest.approx(1 / 9)
    r, _ = focal_variant("focal_raw", raw, denoised, kernel, jnp.float32(0.0))
    assert float(r) == pytest.approx(0.3 * float(kernel.mean()), rel=1e-6)
    r, v = focal_variant("focal_delta", raw, denoised, kernel, jnp.float32(0.05))
    assert float(r) == pytest.approx(1 / 9 - 0.05) and float(v) == pytest.approx(1 / 9)
    r, _ = focal_variant("focal_nokernel", raw, jnp.zeros((3, 3)).at[0, 0].set(1.0), kernel, jnp.float32(0.0))
    assert float(r) == pytest.approx(1 / 9)
    with pytest.raises(ValueError, match="unknown focal variant 'focal_x'.*focal_raw"):
        focal_variant("focal_x", raw, denoised, kernel, 0.0)


def test_clip_reward():
    prompts = jnp.eye(4)  # K = 4 orthogonal prompts
    on_goal = clip_reward(jnp.array([1.0, 0, 0, 0]), prompts, jnp.log(1.0))
    probs = np.exp([1.0, 0, 0, 0]) / np.exp([1.0, 0, 0, 0]).sum()
    assert float(on_goal) == pytest.approx(probs[0] - 0.25, rel=1e-5)
    off_goal = clip_reward(jnp.array([0.0, 1.0, 0, 0]), prompts, jnp.log(1.0))
    assert float(off_goal) == 0.0  # below chance, clipped


def test_novelty_reward_normalises():
    moments = RunningMoments.create()
    pred = jnp.zeros((8, 4))
    target = jnp.ones((8, 4)) * jnp.arange(8)[:, None]
    reward, moments = novelty_reward(pred, target, moments)
    errors = np.linalg.norm(np.asarray(target), axis=-1)
    assert float(moments.mean) == pytest.approx(errors.mean(), rel=1e-3)
    assert np.allclose(np.asarray(reward), errors / np.sqrt(float(moments.var)), rtol=1e-5)
    assert jax.jit(novelty_reward)(pred, target, moments)[0].shape == (8,)
