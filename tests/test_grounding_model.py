"""The grounding model on tiny configs: shapes under jit/vmap, the MaskCLIP readout against hand-computed
references, the temporal length-1 path, the text side, confidence maps, denoising, the oracle, the tokenizer and
target extraction."""

from __future__ import annotations

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from copl_jax.grounding import clip, confidence, prompts, targets, tokenizer
from copl_jax.grounding.layers import LAYER_NORM_EPS, Mlp, attention, shrink_mlp
from copl_jax.grounding.temporal import TemporalConfig, encode_clip, init_temporal, temporal_single
from copl_jax.grounding.text import TextConfig
from copl_jax.grounding.vit import (ViTConfig, _patchify, coarsen_patches, encode_image, encode_image_with_intermediates,
                                    init_vit)
from copl_jax.world import BIOME_NAMES, BLOCK_NAMES, CLASS_NAMES, ITEM_NAMES, MOB_NAMES, TASKS

D = 8
TINY_VIT = ViTConfig(image_hw=(8, 12), patch=4, width=16, depth=2, heads=2, embed_dim=D)  # 2 x 3 patch grid
TINY_TEMPORAL = TemporalConfig(embed_dim=D, depth=2, heads=2, max_frames=4)
TINY_TEXT = TextConfig(width=16, depth=1, heads=2, embed_dim=D)
TINY = clip.GroundingConfig(image=TINY_VIT, temporal=TINY_TEMPORAL, text=TINY_TEXT)


# Everything runs jitted: eager flax dispatches op by op and costs seconds even at these sizes.
_encode_image = jax.jit(encode_image)
_encode_clip = jax.jit(encode_clip)
_temporal_single = jax.jit(temporal_single)
_encode_frames = jax.jit(clip.encode_frames)
_encode_text = jax.jit(clip.encode_text)
_confidence_maps = jax.jit(confidence.confidence_maps)


def _rng(seed):  # test inputs come from numpy: eager jax.random compiles anew for every shape
    return np.random.default_rng(seed)


def _rgb(seed, shape):
    return _rng(seed).integers(0, 256, (*shape, *TINY_VIT.image_hw, 3), dtype=np.uint8)


def _normal(seed, shape):
    return _rng(seed).standard_normal(shape).astype(np.float32)


@pytest.fixture(scope="module")
def vit_params():
    return init_vit(jax.random.key(0), TINY_VIT)


@pytest.fixture(scope="module")
def model():
    return clip.init_grounding(jax.random.key(1), TINY)


@pytest.fixture(scope="module")
def words(model):
    return clip.target_embeddings(model, ["cow", "mushroom cow"], ["cow", "sheep", "pig"])


# ----------------------------------------------------------------------------------------------------------------
# numpy references
# ----------------------------------------------------------------------------------------------------------------
def _np(tree):
    return jax.tree.map(np.asarray, tree)


def _layer_norm(x, p):
    mu = x.mean(-1, keepdims=True)
    var = ((x - mu) ** 2).mean(-1, keepdims=True)
    return (x - mu) / np.sqrt(var + LAYER_NORM_EPS) * p["scale"] + p["bias"]


def _gelu(x):  # flax's default (tanh) approximation
    return 0.5 * x * (1 + np.tanh(np.sqrt(2 / np.pi) * (x + 0.044715 * x**3)))


def _dense(x, p):
    return x @ p["kernel"] + p["bias"]


def _mlp(x, p):
    return _dense(_gelu(_dense(x, p["fc_in"])), p["fc_out"])


def _heads(x, p):  # [T, W] -> [T, N, Hd]
    return np.einsum("tw,wnh->tnh", x, p["kernel"]) + p["bias"]


def _out_proj(x, p):  # [T, N, Hd] -> [T, W]
    return np.einsum("tnh,nhw->tw", x, p["kernel"]) + p["bias"]


def _softmax(x, axis=-1):
    e = np.exp(x - x.max(axis, keepdims=True))
    return e / e.sum(axis, keepdims=True)


def _reference_last_block(tokens, p):
    """tokens float[1 + P, W]: CLS by full softmax attention, patches by the value path only."""
    h = _layer_norm(tokens, p["ln_1"])
    q, k, v = (_heads(h, p["attn"][n]) for n in ("q_proj", "k_proj", "v_proj"))
    scores = np.einsum("nh,tnh->nt", q[0], k) / np.sqrt(q.shape[-1])  # CLS query over every token
    cls_mixed = np.einsum("nt,tnh->nh", _softmax(scores), v)
    cls = tokens[0] + _out_proj(cls_mixed[None], p["attn"]["out_proj"])[0]
    cls = cls + _mlp(_layer_norm(cls, p["ln_2"]), p["mlp"])
    patches = tokens[1:] + _out_proj(v[1:], p["attn"]["out_proj"])
    patches = patches + _mlp(_layer_norm(patches, p["ln_2"]), p["mlp"])
    return np.concatenate([cls[None], patches])


# ----------------------------------------------------------------------------------------------------------------
# image tower
# ----------------------------------------------------------------------------------------------------------------
def test_encode_image_shapes_under_jit_and_vmap(vit_params):
    rgb = _rgb(2, (3, 2))
    image_emb, patch_emb = _encode_image(vit_params, rgb)
    chex.assert_shape(image_emb, (3, 2, D))
    chex.assert_shape(patch_emb, (3, 2, *TINY_VIT.grid, D))
    v_image, v_patch = jax.jit(jax.vmap(encode_image, in_axes=(None, 0)))(vit_params, rgb)
    np.testing.assert_allclose(v_image, image_emb, atol=1e-5)
    np.testing.assert_allclose(v_patch, patch_emb, atol=1e-5)
    chex.assert_tree_all_finite((image_emb, patch_emb))


def test_coarsen_patches_averages_the_fine_patch_embeddings():
    fine_cfg = ViTConfig(image_hw=(8, 16), patch=2, width=16, depth=2, heads=2, embed_dim=D)  # 4 x 8 grid
    fine = init_vit(jax.random.key(3), fine_cfg)
    coarse = coarsen_patches(fine, 4)  # 2 x 4 grid
    assert coarse.config.grid == (2, 4) and coarse.config.width == fine_cfg.width
    rgb = _rng(4).integers(0, 256, (1, 8, 16, 3), dtype=np.uint8)
    x = (rgb / 255.0 - np.asarray(fine_cfg.pixel_mean)) / np.asarray(fine_cfg.pixel_std)

    def embed(p, patch):
        e = p.weights["patch_embedding"]
        return np.asarray(_patchify(jnp.asarray(x, jnp.float32), patch)) @ np.asarray(e["kernel"]) + e["bias"]

    fine_tokens = embed(fine, 2).reshape(4, 8, -1)
    pooled = fine_tokens.reshape(2, 2, 4, 2, -1).mean((1, 3)).reshape(8, -1)
    np.testing.assert_allclose(embed(coarse, 4)[0], pooled, rtol=1e-5, atol=1e-5)
    fine_pos = np.asarray(fine.weights["pos_embedding"])[0]
    coarse_pos = np.asarray(coarse.weights["pos_embedding"])[0]
    np.testing.assert_array_equal(coarse_pos[0], fine_pos[0])  # CLS
    np.testing.assert_allclose(coarse_pos[1:], fine_pos[1:].reshape(2, 2, 4, 2, -1).mean((1, 3)).reshape(8, -1),
                               rtol=1e-6, atol=1e-6)
    assert _encode_image(coarse, rgb)[1].shape == (1, 2, 4, D)
    for bad in (3, 1):
        with pytest.raises(ValueError, match="multiple"):
            coarsen_patches(fine, bad)


@pytest.mark.parametrize("feed_forward", ["gelu", "swiglu"])
def test_shrink_mlp_keeps_the_strongest_units(feed_forward):
    mlp = Mlp(width=6, hidden=8, feed_forward=feed_forward)
    x = _normal(5, (3, 6))
    weights = jax.tree.map(np.asarray, mlp.init(jax.random.key(0), x)["params"])
    w_out = weights["fc_out"]["kernel"].copy()
    w_out[[1, 4, 6]] *= 10.0  # the three units with by far the largest output weights
    weights["fc_out"]["kernel"] = w_out
    small = shrink_mlp(weights, 3, feed_forward)
    assert small["fc_out"]["kernel"].shape == (3, 6)
    assert small["fc_in"]["kernel"].shape == (6, 6 if feed_forward == "swiglu" else 3)
    # the narrow MLP is the wide one with every other unit's output cut
    cut = dict(weights, fc_out=dict(weights["fc_out"], kernel=w_out * np.isin(np.arange(8), [1, 4, 6])[:, None]))
    narrow = Mlp(width=6, hidden=3, feed_forward=feed_forward)
    np.testing.assert_allclose(narrow.apply({"params": small}, x), mlp.apply({"params": cut}, x), rtol=1e-5,
                               atol=1e-5)
    with pytest.raises(ValueError, match="hidden=9"):
        shrink_mlp(weights, 9, feed_forward)


def test_wrong_image_size_is_refused(vit_params):
    with pytest.raises(ValueError, match="8, 12, 3"):
        encode_image(vit_params, jnp.zeros((1, 8, 8, 3), jnp.uint8))


def test_attention_matches_numpy_softmax_attention():
    """[B, T, N, H] queries over [B, S, N, H] keys and values, against a NumPy loop per batch and head."""
    kq, kk, kv = jax.random.split(jax.random.PRNGKey(7), 3)
    q = jax.random.normal(kq, (2, 3, 2, 4)) * 3  # large logits: the max-subtraction must keep exp finite
    k = jax.random.normal(kk, (2, 5, 2, 4)) * 3
    v = jax.random.normal(kv, (2, 5, 2, 4))
    out = np.asarray(jax.jit(attention)(q, k, v))
    qn, kn, vn = (np.asarray(x, np.float64) for x in (q, k, v))
    for b in range(2):
        for n in range(2):
            logits = qn[b, :, n] @ kn[b, :, n].T / 2.0  # sqrt(H) = 2
            w = np.exp(logits - logits.max(-1, keepdims=True))
            expected = (w / w.sum(-1, keepdims=True)) @ vn[b, :, n]
            np.testing.assert_allclose(out[b, :, n], expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(out, jax.nn.dot_product_attention(q, k, v), rtol=1e-5, atol=1e-5)


def test_last_block_matches_hand_reference(vit_params):
    """CLS = plain softmax attention; patches = x + out_proj(v_proj(ln_1(x))), then the MLP; then ln_post + proj."""
    rgb = _rgb(3, (2,))
    image_emb, out = jax.jit(encode_image_with_intermediates)(vit_params, rgb)
    w = _np(vit_params.weights)
    last = f"block{TINY_VIT.depth - 1}"
    for b in range(2):
        tokens_in = np.asarray(out[f"block{TINY_VIT.depth - 2}"][b])
        expected_tokens = _reference_last_block(tokens_in, w[last])
        np.testing.assert_allclose(out[last][b], expected_tokens, rtol=1e-4, atol=1e-4)
        expected_emb = _layer_norm(expected_tokens, w["ln_post"]) @ w["proj"]["kernel"]
        np.testing.assert_allclose(image_emb[b], expected_emb[0], rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(out["patch_emb"][b].reshape(-1, D), expected_emb[1:], rtol=1e-4, atol=1e-4)


def test_patches_do_not_mix_in_a_depth_one_model():
    """With only the MaskCLIP block, a patch's embedding depends on its own pixels alone (CLS still sees all)."""
    params = init_vit(jax.random.key(4), ViTConfig(image_hw=(8, 12), patch=4, width=16, depth=1, heads=2,
                                                   embed_dim=D))
    rgb = _rgb(5, (1,))
    changed = rgb.copy()
    changed[0, 0:4, 4:8] = 255 - changed[0, 0:4, 4:8]  # patch (row 0, col 1)
    (image_a, patches_a), (image_b, patches_b) = _encode_image(params, rgb), _encode_image(params, changed)
    moved = np.abs(np.asarray(patches_a - patches_b)).max(axis=-1)[0]
    assert moved[0, 1] > 1e-3
    moved[0, 1] = 0.0
    np.testing.assert_allclose(moved, 0.0, atol=1e-6)
    assert np.abs(np.asarray(image_a - image_b)).max() > 1e-4


def test_patches_mix_through_earlier_blocks(vit_params):
    """The contrast: blocks before the last run normal attention, so at depth 2 every patch feels the change."""
    rgb = _rgb(5, (1,))
    changed = rgb.copy()
    changed[0, 0:4, 4:8] = 255 - changed[0, 0:4, 4:8]
    _, patches_a = _encode_image(vit_params, rgb)
    _, patches_b = _encode_image(vit_params, changed)
    assert np.abs(np.asarray(patches_a - patches_b)).max(axis=-1).min() > 1e-6


# ----------------------------------------------------------------------------------------------------------------
# temporal model and text tower
# ----------------------------------------------------------------------------------------------------------------
def test_temporal_single_equals_a_length_one_clip():
    params = init_temporal(jax.random.key(6), TINY_TEMPORAL)
    emb = _normal(7, (2, *TINY_VIT.grid, D))
    single = _temporal_single(params, emb)
    chex.assert_shape(single, emb.shape)
    np.testing.assert_allclose(single, _encode_clip(params, emb[..., None, :]), rtol=1e-5, atol=1e-5)
    clip_emb = _encode_clip(params, _normal(8, (3, TINY_TEMPORAL.max_frames, D)))
    chex.assert_shape(clip_emb, (3, D))
    with pytest.raises(ValueError, match="max_frames"):
        encode_clip(params, jnp.zeros((1, TINY_TEMPORAL.max_frames + 1, D)))


def test_encode_frames_aligns_patches_through_the_temporal_model(model):
    rgb = _rgb(9, (2,))
    image_emb, patch_emb = _encode_frames(model, rgb)
    raw_image, raw_patch = _encode_image(model.image, rgb)
    np.testing.assert_allclose(image_emb, raw_image, atol=1e-6)
    np.testing.assert_allclose(patch_emb, _temporal_single(model.temporal, raw_patch), rtol=1e-5, atol=1e-5)
    chex.assert_shape(jax.jit(clip.encode_video)(model, jnp.stack([image_emb] * 4, axis=1)), (2, D))


def test_text_pools_at_eos_and_ignores_padding(model):
    tokens = tokenizer.tokenize(["a photo of a cow.", "sheep"])
    emb = _encode_text(model, jnp.asarray(tokens))
    chex.assert_shape(emb, (2, D))
    scribbled = tokens.copy()
    scribbled[tokens == tokenizer.PAD_ID] = tokenizer.WORD_ID["pig"]  # causal: nothing after <eos> reaches it
    np.testing.assert_allclose(_encode_text(model, jnp.asarray(scribbled)), emb, rtol=1e-5, atol=1e-5)
    assert np.abs(np.asarray(emb[0] - emb[1])).max() > 1e-4


def test_text_embedding_is_a_unit_template_ensemble(model):
    emb = clip.embed_words(model, ["cow", "mushroom cow", "tree"])
    chex.assert_shape(emb, (3, D))
    np.testing.assert_allclose(np.linalg.norm(emb, axis=-1), 1.0, rtol=1e-5)
    sentences = np.asarray(_encode_text(model, jnp.asarray(tokenizer.tokenize(prompts.prompt_texts("cow")))))
    mean = (sentences / np.linalg.norm(sentences, axis=-1, keepdims=True)).mean(0)
    np.testing.assert_allclose(emb[0], mean / np.linalg.norm(mean), rtol=1e-4, atol=1e-5)


def test_logit_scale_init_and_clamp(model):
    np.testing.assert_allclose(model.logit_scale, math.log(1 / 0.07), rtol=1e-6)
    np.testing.assert_allclose(clip.clamped_logit_scale(model), math.log(1 / 0.07), rtol=1e-6)
    hot = model.replace(logit_scale=jnp.float32(10.0))
    np.testing.assert_allclose(clip.clamped_logit_scale(hot), math.log(100.0), rtol=1e-6)
    grad = jax.grad(lambda s: clip.clamped_logit_scale(model.replace(logit_scale=s)))
    assert grad(jnp.float32(10.0)) == 0.0 and grad(jnp.float32(1.0)) == 1.0


def test_towers_must_share_the_embedding_dim():
    with pytest.raises(ValueError, match="embedding dim"):
        clip.GroundingConfig(image=TINY_VIT, temporal=TemporalConfig(embed_dim=16, heads=2), text=TINY_TEXT)


# ----------------------------------------------------------------------------------------------------------------
# confidence maps
# ----------------------------------------------------------------------------------------------------------------
def _reference_probs(patch, word_embs, logit_scale):
    unit = lambda x: x / np.linalg.norm(x, axis=-1, keepdims=True)  # noqa: E731
    return _softmax(np.exp(logit_scale) * unit(patch) @ unit(word_embs).T)


def test_confidence_map_matches_numpy_softmax():
    patch, word_embs = _normal(10, (2, 3, 4, D)), _normal(11, (5, D))
    scale = np.float32(math.log(1 / 0.07))
    maps = _confidence_maps(patch, word_embs[0], word_embs[1:], scale)
    probs = _reference_probs(patch, word_embs, scale)
    np.testing.assert_allclose(maps.confidence, probs[..., 0], rtol=1e-4, atol=1e-6)
    np.testing.assert_array_equal(maps.target_is_argmax, probs.argmax(-1) == 0)
    assert (np.asarray(maps.confidence) >= 0).all() and (np.asarray(maps.confidence) <= 1).all()
    all_words = confidence.word_probabilities(patch, word_embs, scale)
    np.testing.assert_allclose(np.asarray(all_words).sum(-1), 1.0, rtol=1e-5)
    np.testing.assert_allclose(jax.jit(confidence.confidence_map)(patch, word_embs[0], word_embs[1:], scale),
                               maps.confidence, rtol=1e-6)


def test_negative_mask_removes_a_word_from_the_softmax():
    patch, word_embs = _normal(12, (3, 4, D)), _normal(13, (4, D))
    mask = np.array([True, False, True])
    maps = _confidence_maps(patch, word_embs[0], word_embs[1:], 2.0, mask)
    probs = _reference_probs(patch, word_embs[[0, 1, 3]], 2.0)
    np.testing.assert_allclose(maps.confidence, probs[..., 0], rtol=1e-4, atol=1e-6)
    np.testing.assert_array_equal(maps.target_is_argmax, probs.argmax(-1) == 0)


def test_denoise_hand_case():
    conf = jnp.array([[0.9, 0.15, 0.5], [0.2, 0.21, 0.6]])
    target_wins = jnp.array([[True, True, False], [True, True, True]])
    expected = np.array([[1.0, 0.0, 0.0],   # 0.15 below tau; 0.5 lost to a negative word
                         [0.0, 1.0, 1.0]])  # 0.2 is not above tau
    np.testing.assert_array_equal(confidence.denoise(conf, target_wins), expected)
    np.testing.assert_array_equal(confidence.denoise(conf, target_wins, tau=0.55), [[1, 0, 0], [0, 0, 1]])


def test_oracle_map_hand_case():
    seg = np.zeros((4, 6), np.int32)
    seg[0, 0] = 7  # 1 of the 4 pixels of patch (0, 0)
    seg[2:4, 2:4] = 9  # all of patch (1, 1)
    seg[0:2, 4] = 7  # half of patch (0, 2)
    seg[3, 5] = 3  # another class: not counted
    expected = np.array([[0.25, 0.0, 0.5], [0.0, 1.0, 0.0]], np.float32)
    ids = jnp.array([7, 9, -1])  # -1 pads to a fixed length and matches nothing
    np.testing.assert_allclose(jax.jit(confidence.oracle_confidence_map, static_argnums=2)(seg, ids, 2), expected)
    batched = jax.vmap(confidence.oracle_confidence_map, in_axes=(0, 0, None))(
        np.stack([seg, seg]), jnp.array([[7, 9, -1], [3, -1, -1]]), 2)
    np.testing.assert_allclose(batched[1], [[0, 0, 0], [0, 0, 0.25]])


def test_task_confidence_maps_index_a_shared_table(model, words):
    assert words.negative_mask.tolist() == [[False, True, True], [True, True, True]]
    chex.assert_shape((words.target, words.negative), ((2, D), (3, D)))
    patch = _encode_frames(model, _rgb(12, (4,)))[1]
    task_ids = jnp.array([0, 1, 1, 0])
    maps = jax.jit(jax.vmap(clip.task_confidence_maps, in_axes=(0, None, 0)))(patch, words, task_ids)
    chex.assert_shape((maps.confidence, maps.target_is_argmax), ((4, *TINY_VIT.grid),) * 2)
    direct = _confidence_maps(patch[0], words.target[0], words.negative[1:], words.logit_scale)
    np.testing.assert_allclose(maps.confidence[0], direct.confidence, rtol=1e-5, atol=1e-7)


# ----------------------------------------------------------------------------------------------------------------
# tokenizer and prompts
# ----------------------------------------------------------------------------------------------------------------
def test_tokenizer_round_trip_fixed_length_and_unknown_words():
    texts = ["a close-up photo of a mushroom cow.", "there is the red flower in the scene.", "hunt a llama"]
    tokens = tokenizer.tokenize(texts)
    assert tokens.dtype == np.int32 and tokens.shape == (3, tokenizer.CONTEXT_LENGTH)
    assert tokenizer.detokenize(tokens) == texts
    assert (tokens[:, 0] == tokenizer.BOS_ID).all()
    unknown = tokenizer.tokenize("Hunt a Zebra!", context_length=8)[0]
    assert unknown.tolist() == [tokenizer.BOS_ID, tokenizer.WORD_ID["hunt"], tokenizer.WORD_ID["a"],
                                tokenizer.UNK_ID, tokenizer.WORD_ID["!"], tokenizer.EOS_ID, 0, 0]


def test_tokenizer_refuses_or_truncates_long_texts():
    with pytest.raises(ValueError, match="context_length=6"):
        tokenizer.tokenize("a photo of the hard to see cow.", context_length=6)
    cut = tokenizer.tokenize("a photo of the hard to see cow.", context_length=6, truncate=True)[0]
    assert cut[-1] == tokenizer.EOS_ID and tokenizer.detokenize(cut[None]) == ["a photo of the"]


def test_vocabulary_covers_the_world_the_templates_and_the_instructions():
    names = [n.replace("_", " ") for n in (*CLASS_NAMES, *BLOCK_NAMES, *ITEM_NAMES, *MOB_NAMES, *BIOME_NAMES)]
    texts = [*names, *prompts.TEMPLATES, *prompts.NEGATIVE_WORDS, *prompts.PAPER_NEGATIVE_WORDS,
             *targets.KNOWLEDGE, *targets.TARGET_WORDS, *(i.text for ts in TASKS.values() for i in ts),
             "hunt a cow on plains with a diamond sword", "obtain milk from a cow in plains with an empty bucket",
             "shear a sheep in plains with shears", "chop trees to obtain log with a golden axe"]
    unknown = {w for t in texts for w in tokenizer.split_words(t.replace("{}", "")) if w not in tokenizer.WORD_ID}
    assert not unknown, f"append these words to tokenizer._WORDS: {sorted(unknown)}"
    longest = max(len(tokenizer.split_words(t.format("mushroom cow"))) for t in prompts.TEMPLATES)
    assert longest + 2 <= tokenizer.CONTEXT_LENGTH


def test_templates_and_negative_words():
    assert len(prompts.CLIP_IMAGENET_TEMPLATES) == 80 and len(prompts.TEMPLATES) == 85
    assert all(t.count("{}") == 1 for t in prompts.TEMPLATES)
    assert prompts.TEMPLATES[:2] == ("a bad photo of a {}.", "a photo of many {}.")
    assert len(set(prompts.PAPER_NEGATIVE_WORDS)) == len(prompts.PAPER_NEGATIVE_WORDS) == 71
    assert {"cow", "mushroom cow", "tree", "leaves", "flower", "water", "sand", "dirt", "sky"} <= set(
        prompts.NEGATIVE_WORDS)
    assert "red flower" not in prompts.NEGATIVE_WORDS and "log" not in prompts.NEGATIVE_WORDS
    assert prompts.negatives_for("cow") == tuple(w for w in prompts.NEGATIVE_WORDS if w != "cow")
    chex.assert_shape(prompts.template_tokens(["cow", "tall grass"]), (2, 85, tokenizer.CONTEXT_LENGTH))


# ----------------------------------------------------------------------------------------------------------------
# targets
# ----------------------------------------------------------------------------------------------------------------
def test_extract_target_recovers_every_task_target():
    for task_set in TASKS.values():
        for instruction in task_set:
            assert targets.extract_target(instruction.text) == instruction.target_word, instruction.text


@pytest.mark.parametrize("instruction, target", [
    ("Harvest wool", "sheep"), ("Collect beef", "cow"), ("Get mutton as food", "sheep"),  # the paper's GPT-4 cases
    ("Harvest a flower", "flower"), ("Hunt a cow", "cow"),
    ("hunt a cow in plains with a diamond sword", "cow"), ("chop trees to obtain log with a golden axe", "tree"),
    ("obtain milk from a cow in plains with an empty bucket", "cow"),
    ("collect milk from a mushroom cow", "mushroom cow"),
    ("fill a bucket with water", "water"), ("pick a red flower", "flower"), ("collect eggs", "chicken"),
    ("Hunt two cows.", "cow"), ("break the tall grass", "tall grass"),
])
def test_extract_target_cases(instruction, target):
    assert targets.extract_target(instruction) == target


def test_extract_target_names_the_instruction_when_nothing_is_known():
    with pytest.raises(ValueError, match=r"'build a house'.*known targets: sky, grass"):
        targets.extract_target("build a house")


def test_target_class_ids():
    flowers = targets.target_class_ids("flower")
    assert sorted(CLASS_NAMES[i] for i in flowers) == ["blue_flower", "red_flower", "white_flower", "yellow_flower"]
    assert [CLASS_NAMES[i] for i in targets.target_class_ids("tree")] == ["log"]
    assert [CLASS_NAMES[i] for i in targets.target_class_ids("mushroom cow")] == ["mushroom_cow"]
    assert set(targets.TARGET_WORDS) >= {i.target_word for ts in TASKS.values() for i in ts}
    with pytest.raises(ValueError, match="zebra"):
        targets.target_class_ids("zebra")
