"""Speed ceiling of a hybrid grounding tower, with fresh weights: is it worth pretraining?

The shipped tower (``40x64/p4``) runs all three blocks on 1 + 160 tokens (the 10 x 16 patch grid). The hybrid one
keeps the 10 x 16 map where the confidence map is read out and mixes tokens on a coarser grid:

- patch embedding on 4-pixel patches (160 tokens), position embedding, ``ln_pre``;
- each 2 x 2 group of fine tokens merged into one (a dense layer over the four concatenated): 40 tokens + CLS;
- the mixing blocks (all but the last) on those 41 tokens;
- every coarse token projected back and added to the four fine tokens it covers;
- the MaskCLIP block, ``ln_post``, ``proj`` and the temporal model on 1 + 160 tokens, as shipped.

Both towers run the trainer's grounding forward (image embedding and per-patch embeddings through the temporal
model) on 36 frames in chunks of 12, timed in turn; XLA's FLOP count per frame beside. Weights are random: this
measures what pretraining such a tower could buy in speed, not how well it would ground. A probe, not part of the
suite (docs/performance.md).

    python -m benchmarks.probes.bench_hybrid_tower [repeats=21]
    python -m benchmarks.probes.bench_hybrid_tower --help     # every key

Writes benchmarks/probes/results/hybrid_tower.{json,md}.
"""

from __future__ import annotations

import statistics
import sys
import time

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.common import PROBE_RESULTS, machine, write_results, xla_flops
from copl_jax import cli
from copl_jax.grounding.layers import EMBEDDING_INIT, LAYER_NORM_EPS, EncoderBlock
from copl_jax.grounding.temporal import TemporalConfig, TemporalTransformer
from copl_jax.grounding.vit import DEFAULT_VIT, ViT, ViTConfig, _patchify

FRAMES, CHUNK = 36, 12  # the trainer's call at 32 envs: 32 next frames + 4 final-frame slots, in chunks of 12


class HybridViT(nn.Module):
    """rgb uint8[B, H, W, 3] -> (image_emb [B, D], patch_emb [B, P, D]); mixing on 2 x 2-merged tokens."""

    config: ViTConfig

    @nn.compact
    def __call__(self, rgb: jax.Array) -> tuple[jax.Array, jax.Array]:
        cfg = self.config
        (gh, gw), w, b = cfg.grid, cfg.width, rgb.shape[0]
        x = (rgb.astype(jnp.float32) / 255.0 - jnp.asarray(cfg.pixel_mean)) / jnp.asarray(cfg.pixel_std)
        fine = nn.Dense(w, name="patch_embedding")(_patchify(x, cfg.patch))
        fine = fine + self.param("pos_embedding", EMBEDDING_INIT, (1, cfg.num_patches, w))
        fine = nn.LayerNorm(epsilon=LAYER_NORM_EPS, name="ln_pre")(fine)
        groups = fine.reshape(b, gh // 2, 2, gw // 2, 2, w).transpose(0, 1, 3, 2, 4, 5)
        coarse = nn.Dense(w, name="merge")(groups.reshape(b, (gh // 2) * (gw // 2), 4 * w))
        cls = jnp.broadcast_to(self.param("cls", EMBEDDING_INIT, (1, 1, w)), (b, 1, w))
        tokens = jnp.concatenate([cls, coarse], axis=1)
        for i in range(cfg.depth - 1):
            tokens = EncoderBlock(w, cfg.heads, cfg.mlp_ratio, name=f"block{i}")(tokens)
        back = nn.Dense(w, name="unmerge")(tokens[:, 1:]).reshape(b, gh // 2, 1, gw // 2, 1, w)
        back = jnp.broadcast_to(back, (b, gh // 2, 2, gw // 2, 2, w)).reshape(b, gh * gw, w)
        tokens = jnp.concatenate([tokens[:, :1], fine + back], axis=1)
        tokens = EncoderBlock(w, cfg.heads, cfg.mlp_ratio, name=f"block{cfg.depth - 1}").maskclip(tokens)
        tokens = nn.LayerNorm(epsilon=LAYER_NORM_EPS, name="ln_post")(tokens)
        emb = nn.Dense(cfg.embed_dim, use_bias=False, name="proj")(tokens)
        return emb[:, 0], emb[:, 1:]


def grounding_forward(tower: nn.Module, key: jax.Array, rgb: jax.Array):
    """(compiled fn(tower params, temporal params, rgb), its arguments, XLA MFLOP per frame)."""
    temporal = TemporalTransformer(TemporalConfig())
    tower_params = tower.init(key, rgb[:1])
    temporal_params = temporal.init(jax.random.fold_in(key, 1), jnp.zeros((1, 16, TemporalConfig().embed_dim)))

    def forward(tower_params, temporal_params, rgb):
        def chunk(frames):
            image_emb, patches = tower.apply(tower_params, frames)
            if isinstance(patches, dict):  # the shipped ViT returns its named intermediates
                patches = patches["patch_emb"].reshape(frames.shape[0], -1, patches["patch_emb"].shape[-1])
            return image_emb, temporal.apply(temporal_params, patches, method=TemporalTransformer.single)

        return jax.lax.map(chunk, rgb.reshape(FRAMES // CHUNK, CHUNK, *rgb.shape[1:]))

    args = (tower_params, temporal_params, rgb)
    compiled = jax.jit(forward).lower(*args).compile()
    flops = xla_flops(compiled)  # XLA counts the mapped body once: one chunk
    return compiled, args, (flops / CHUNK / 1e6 if flops else float("nan"))


COMMAND = cli.Command(
    "python -m benchmarks.probes.bench_hybrid_tower", __doc__.split("\n\n")[0],
    cli.Key("repeats", cli.Int(ge=1), 21, "timed calls per tower, interleaved"),
    cli.Key("out", cli.Str(nonempty=True), "hybrid_tower", "stem of the results files"),
    notes="The two towers: the module docstring of benchmarks/probes/bench_hybrid_tower.py.",
    examples=("python -m benchmarks.probes.bench_hybrid_tower repeats=21",),
)


def main(argv=None) -> dict:
    args = COMMAND.parse(argv)
    rgb = jnp.asarray(np.random.default_rng(0).integers(0, 256, (FRAMES, *DEFAULT_VIT.image_hw, 3)), jnp.uint8)
    towers = {"shipped layout (3 blocks on 10 x 16)": ViT(DEFAULT_VIT),
              "hybrid (2 mixing blocks on 5 x 8, MaskCLIP block on 10 x 16)": HybridViT(DEFAULT_VIT)}
    built = {label: grounding_forward(t, jax.random.PRNGKey(i), rgb) for i, (label, t) in enumerate(towers.items())}
    for fn, fn_args, _ in built.values():  # warm-up
        jax.block_until_ready(fn(*fn_args))
    times = {label: [] for label in built}
    for _ in range(args.repeats):
        for label, (fn, fn_args, _) in built.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*fn_args))
            times[label].append(time.perf_counter() - t0)
    base, hybrid = list(built)
    ratios = np.array(times[base]) / np.array(times[hybrid])
    rows = [{"tower": label, "mflop_per_frame": built[label][2], "ms_per_call": statistics.median(t) * 1e3,
             "frames_per_s": FRAMES / statistics.median(t)} for label, t in times.items()]
    command = "python -m benchmarks.probes.bench_hybrid_tower " + " ".join(argv if argv is not None else sys.argv[1:])
    md = ["## Hybrid grounding tower: speed ceiling (fresh weights)\n",
          f"Machine: {machine()}. Command: `{command.strip()}`\n",
          f"Grounding forward (ViT + temporal model on every patch) on {FRAMES} frames in chunks of {CHUNK}, median "
          f"of {args.repeats} interleaved calls.\n",
          "| tower | XLA MFLOP per frame | ms per call | frames/s |", "|---|---|---|---|"]
    md += [f"| {r['tower']} | {r['mflop_per_frame']:.1f} | {r['ms_per_call']:.1f} | {r['frames_per_s']:.0f} |"
           for r in rows]
    q1, q2, q3 = np.percentile(ratios, [25, 50, 75])
    md.append(f"\nHybrid speed-up, call by call: median {q2:.2f}x (quartiles {q1:.2f}-{q3:.2f}x).")
    markdown = "\n".join(md) + "\n"
    print(markdown)
    payload = {"machine": machine(), "command": command.strip(), "rows": rows,
               "speedup_median": float(q2), "speedup_quartiles": [float(q1), float(q3)],
               "runs_s": times}
    write_results(args.out, payload, markdown, PROBE_RESULTS)
    return payload


if __name__ == "__main__":
    main()
