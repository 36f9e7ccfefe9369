"""Rewards against hand-computed values, and the trainer's reward objects against the functions they wrap."""

from __future__ import annotations

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from copl_jax.rewards import (
    REWARD_NAMES,
    Focal,
    MineClip,
    NdClip,
    RewardState,
    RunningMoments,
    Sparse,
    clip_reward,
    focal_reward,
    focal_variant,
    gaussian_kernel,
    init_novelty,
    make_reward,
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


# ---------------------------------------------------------------------------------------------------- the trainer's
@struct.dataclass
class Views:
    """A batch of frames as the trainer's rewards see them (the fields of rollout.FrameView)."""

    image_emb: jax.Array
    raw_map: jax.Array
    reward_map: jax.Array
    pooled: jax.Array


def _views(key, b=3, grid=(2, 3), dim=64, pooled=18) -> Views:
    k_emb, k_raw, k_map, k_pool = jax.random.split(key, 4)
    emb = jax.random.normal(k_emb, (b, dim))
    return Views(image_emb=emb / jnp.linalg.norm(emb, axis=-1, keepdims=True),
                 raw_map=jax.random.uniform(k_raw, (b, *grid)),
                 reward_map=(jax.random.uniform(k_map, (b, *grid)) > 0.5).astype(jnp.float32),
                 pooled=jax.random.uniform(k_pool, (b, pooled)))


def _grounder(params=None, dim=64, tasks=2, prompts=4):
    emb = jax.random.normal(jax.random.PRNGKey(9), (tasks, prompts, dim))
    return SimpleNamespace(kernel=gaussian_kernel(2, 3), zero_frame_emb=jnp.full((dim,), 0.125), params=params,
                           prompts=emb / jnp.linalg.norm(emb, axis=-1, keepdims=True),
                           words=SimpleNamespace(logit_scale=jnp.float32(np.log(50.0))))


def test_make_reward_builds_each_reward_with_its_coefficient():
    kinds = {"focal": Focal, "focal_raw": Focal, "focal_delta": Focal, "focal_nokernel": Focal, "mineclip": MineClip,
             "ndclip": NdClip, "sparse": Sparse}
    assert tuple(kinds) == REWARD_NAMES
    for name, kind in kinds.items():
        reward = make_reward(name, focal_coef=5.0, clip_coef=1.5, novelty_coef=0.3, embed_dim=64)
        assert type(reward) is kind and reward.name == name
        assert reward.coef == {Focal: 5.0, MineClip: 1.5, NdClip: 0.3, Sparse: 0.0}[kind]
    with pytest.raises(ValueError, match="unknown reward 'dense'; accepted: focal, .*sparse"):
        make_reward("dense")


@pytest.mark.parametrize("variant", ["focal", "focal_raw", "focal_delta", "focal_nokernel"])
def test_focal_rewards_pay_the_variant_and_carry_the_next_frames_value(variant):
    seen, after = _views(jax.random.PRNGKey(1)), _views(jax.random.PRNGKey(2))
    g, reward = _grounder(), make_reward(variant)
    state = reward.start(seen, g)
    state = state.replace(prev_focal=jnp.array([0.1, 0.0, 0.3]))
    intrinsic, carry, moments = reward.step(state, seen, after, jnp.array([False, True, False]), jnp.zeros(3, int),
                                            g, None)
    want, _ = focal_variant(variant, seen.raw_map, seen.reward_map, g.kernel, state.prev_focal)
    np.testing.assert_allclose(intrinsic, want, rtol=1e-6)
    _, next_value = focal_variant(variant, after.raw_map, after.reward_map, g.kernel, 0.0)
    np.testing.assert_allclose(carry.prev_focal, next_value, rtol=1e-6)
    np.testing.assert_array_equal(carry.window, state.window)  # [B, 1, D]: unused by focal rewards
    assert moments is None and state.window.shape == (3, 1, 64)


def test_mineclip_scores_a_rolling_window_that_restarts_with_each_episode():
    from copl_jax.grounding.clip import GroundingConfig, encode_video, init_grounding
    from copl_jax.grounding.vit import ViTConfig

    params = init_grounding(jax.random.PRNGKey(0), GroundingConfig(image=ViTConfig(image_hw=(8, 12), patch=4,
                                                                                   width=16, depth=1, heads=2,
                                                                                   embed_dim=64)))
    g, reward = _grounder(params), make_reward("mineclip")
    first, seen, after = (_views(jax.random.PRNGKey(k)) for k in (1, 2, 3))
    state = reward.start(first, g)
    assert state.window.shape == (3, 16, 64)
    np.testing.assert_array_equal(state.window[:, :15], np.full((3, 15, 64), 0.125))  # black frames before
    np.testing.assert_array_equal(state.window[:, 15], first.image_emb)
    task = jnp.array([0, 1, 1])
    done = jnp.array([False, True, False])
    intrinsic, carry, _ = reward.step(state, seen, after, done, task, g, None)
    rolled = jnp.concatenate([state.window[:, 1:], seen.image_emb[:, None]], axis=1)
    want = jax.vmap(clip_reward, in_axes=(0, 0, None))(encode_video(params, rolled), g.prompts[task],
                                                        g.words.logit_scale)
    np.testing.assert_allclose(intrinsic, want, rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(np.asarray(carry.window)[[0, 2]], np.asarray(rolled)[[0, 2]])  # moved by one
    np.testing.assert_array_equal(carry.window[1], reward.start(after, g).window[1])  # ended: a fresh window


def test_ndclip_normalises_its_error_and_learns_the_frames():
    reward, g = make_reward("ndclip", embed_dim=64), _grounder()
    views = _views(jax.random.PRNGKey(4), b=8)
    novelty = init_novelty(jax.random.PRNGKey(5), 64, 18)
    intrinsic, carry, moments = reward.step(reward.start(views, g), views, views, jnp.zeros(8, bool),
                                            jnp.zeros(8, int), g, novelty)
    prediction = reward.net.apply(novelty.params, views.pooled)
    want, want_moments = novelty_reward(prediction, views.image_emb, novelty.moments)
    np.testing.assert_allclose(intrinsic, want, rtol=1e-6)
    assert float(moments.count) == pytest.approx(float(want_moments.count))
    stacked = jax.tree.map(lambda x: jnp.stack([x] * 4), views)  # [T, B] frames of a rollout
    train = jax.jit(reward.train)
    losses = []
    for k in range(20):
        novelty, loss = train(novelty, stacked, jax.random.PRNGKey(k))
        losses.append(float(loss))
    assert losses[-1] < 0.5 * losses[0]  # the predictor learns the frames it saw
    with pytest.raises(ValueError, match="ndclip needs the runner's novelty state"):
        reward.step(carry, views, views, jnp.zeros(8, bool), jnp.zeros(8, int), g, None)


def test_sparse_pays_nothing_and_every_reward_carries_the_same_state():
    g, views = _grounder(), _views(jax.random.PRNGKey(6))
    intrinsic, carry, moments = make_reward("sparse").step(make_reward("sparse").start(views, g), views, views,
                                                           jnp.zeros(3, bool), jnp.zeros(3, int), g, None)
    np.testing.assert_array_equal(intrinsic, np.zeros(3))
    assert moments is None
    layouts = {name: jax.tree.structure(make_reward(name).start(views, g)) for name in ("focal", "sparse", "ndclip")}
    assert len(set(layouts.values())) == 1  # the checkpoint layout does not depend on the reward
    assert isinstance(carry, RewardState)


def test_the_readme_focal_reward_example_runs_and_prints_what_it_says(capsys):
    """The README's "in your own project" example, run as written from the repository root: the shipped model's
    focal reward on five committed frames of an expert's hunt_cow episode matches the figures its comment quotes."""
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme.split("## The focal reward and the grounding model in your own project", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(Path(__file__).resolve().parents[1])  # the example's image path is the repository's
        exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    quoted = re.search(r"view: \[([^\]]*)\]", code).group(1)
    got = np.array(printed.strip().strip("[]").split(), float)
    # within one patch's worth of reward (a patch at the kernel's peak adds 1/160 of it): another CPU or XLA version
    # may move a patch across the denoising threshold; the cow is in view and paid for on every one of these steps
    np.testing.assert_allclose(got, np.array(quoted.split(), float), atol=1 / 160 + 1e-3)
    assert (got > 0).all()
