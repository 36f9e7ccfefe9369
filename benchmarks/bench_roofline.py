"""Roofline: the machine's measured matmul peak, the grounding forward's FLOPs per frame (XLA cost analysis), its
measured frames/s at 64 frames a batch, and the fraction of peak it reaches; plus variants that might be faster
(``jax.nn.dot_product_attention`` instead of the shipped head-major ``layers.attention``, bf16 params and activations,
the batch as ``lax.map`` over small chunks, a bigger batch), each checked against the shipped fp32 output.

    python -m benchmarks.bench_roofline [batch=64] [repeats=5] [calls=8] [matmul=2048]
    python -m benchmarks.bench_roofline --help     # every key

The grounding forward is what stage (c) of bench_stages.py runs on every frame: ``clip.encode_frames`` (ViT with
the MaskCLIP readout, then the temporal model on every patch), ``task_confidence_maps`` for each frame's task
target and ``confidence.denoise``, shipped weights, target embeddings computed once outside. Frames are random
uint8 (the cost does not depend on content). Variants are made here, without touching the model files: the
attention swap patches ``copl_jax.grounding.layers.attention`` while tracing, bf16 casts the params and, through
``flax.linen.intercept_methods``, every module's floating inputs. Each timed run is ``calls=`` calls; the median of
``repeats=`` interleaved runs is reported, as wall-clock rate and as CPU-time x cores rate (the steadier figure
on a machine shared with other jobs; on an accelerator it is meaningless and the wall rate is the one to read).
The training program's FLOPs per env step are added (``train_flops`` below, from the loop-free programs of
``benchmarks.train_programs.flops_programs``). Writes benchmarks/results/roofline.{json,md}.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import time

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.common import compile_timed, fmt_bytes, machine, write_results, xla_flops, xla_memory
from copl_jax import cli


# ------------------------------------------------------------------------------------------------- timing
def time_interleaved(fns: dict, repeats: int, calls: int) -> dict:
    """fns: label -> (compiled, args, units per call). Median units/s, wall and CPU-time x cores."""
    cores = os.cpu_count() or 1
    out = {label: {"wall": [], "cpu": []} for label in fns}
    for label, (f, a, _) in fns.items():  # warm-up
        jax.block_until_ready(f(*a))
    for _ in range(repeats):
        for label, (f, a, units) in fns.items():
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(calls):
                res = f(*a)
            jax.block_until_ready(res)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            out[label]["wall"].append(units * calls / wall)
            out[label]["cpu"].append(units * calls * cores / max(cpu, 1e-9))
    for r in out.values():
        r["wall_rate"], r["cpu_rate"] = statistics.median(r["wall"]), statistics.median(r["cpu"])
    return out


# ------------------------------------------------------------------------------------------------- matmul peak
def matmul_fns(n: int) -> dict:
    out = {}
    for dtype in (jnp.float32, jnp.bfloat16):
        a = jax.random.normal(jax.random.PRNGKey(1), (n, n), jnp.float32).astype(dtype)
        b = jax.random.normal(jax.random.PRNGKey(2), (n, n), jnp.float32).astype(dtype)
        compiled, times = compile_timed(jax.jit(jnp.dot), a, b)
        out[f"matmul {n}x{n} {jnp.dtype(dtype).name}"] = (compiled, (a, b), 2.0 * n**3, xla_flops(compiled))
    return out


# ------------------------------------------------------------------------------------------------- variants
@contextlib.contextmanager
def dpa_attention():
    """While tracing: the model's ``layers.attention`` becomes ``jax.nn.dot_product_attention`` (the generic
    kernel the head-major layout is measured against), to keep the comparison in every run."""
    from copl_jax.grounding import layers

    original = layers.attention
    layers.attention = lambda q, k, v: jax.nn.dot_product_attention(q, k, v)
    try:
        yield
    finally:
        layers.attention = original


def _cast_floats(tree, dtype):
    return jax.tree.map(lambda x: x.astype(dtype) if isinstance(x, jax.Array) and jnp.issubdtype(x.dtype, jnp.floating)
                        else x, tree)


@contextlib.contextmanager
def bf16_activations():
    """While tracing: every flax module call gets its floating array inputs as bf16 (with bf16 params, that makes
    every matmul, LayerNorm and attention a bf16 op)."""

    def interceptor(next_fun, args, kwargs, context):
        return next_fun(*_cast_floats(args, jnp.bfloat16), **_cast_floats(kwargs, jnp.bfloat16))

    with nn.intercept_methods(interceptor):
        yield


def grounding_forward(gparams, words, chunk: int = 0):
    """jitted (gparams, rgb uint8[B, H, W, 3], task_id int[B]) -> (image_emb, confidence, reward map).

    ``chunk`` > 0: the batch goes through the same forward ``chunk`` frames at a time (``lax.map`` over
    B / chunk slices), so each op's activations stay small enough for the CPU's caches."""
    from copl_jax.grounding import clip
    from copl_jax.grounding.confidence import denoise

    def forward(params, rgb, task_id):
        image_emb, patch_emb = clip.encode_frames(params, rgb)
        maps = jax.vmap(clip.task_confidence_maps, in_axes=(0, None, 0))(patch_emb, words, task_id)
        return image_emb.astype(jnp.float32), maps.confidence.astype(jnp.float32), denoise(*maps)

    if not chunk:
        return jax.jit(forward)

    def chunked(params, rgb, task_id):
        b = rgb.shape[0]
        if b % chunk:
            raise ValueError(f"batch {b} is not a multiple of chunk {chunk}")
        xs = (rgb.reshape(b // chunk, chunk, *rgb.shape[1:]), task_id.reshape(b // chunk, chunk))
        out = jax.lax.map(lambda x: forward(params, *x), xs)
        return jax.tree.map(lambda y: y.reshape(b, *y.shape[2:]), out)

    return jax.jit(chunked)


def part_flops(gparams, words, rgb, task_id) -> dict:
    """FLOPs per frame of the forward's parts: ViT (with MaskCLIP readout), temporal model on the patches, maps."""
    from copl_jax.grounding import clip
    from copl_jax.grounding.temporal import temporal_single
    from copl_jax.grounding.vit import encode_image

    b = rgb.shape[0]
    _, patch = jax.jit(encode_image)(gparams.image, rgb)
    patch_t = jax.jit(temporal_single)(gparams.temporal, patch)
    parts = {
        "ViT + MaskCLIP readout": (jax.jit(encode_image), (gparams.image, rgb)),
        "temporal model on every patch": (jax.jit(temporal_single), (gparams.temporal, patch)),
        "confidence maps + denoise": (jax.jit(lambda p, t: jax.vmap(clip.task_confidence_maps, in_axes=(0, None, 0))(
            p, words, t)), (patch_t, task_id)),
    }
    out = {}
    for label, (f, a) in parts.items():
        compiled, _ = compile_timed(f, *a)
        flops = xla_flops(compiled)
        out[label] = None if flops is None else flops / b
    return out


def analytic_vit_flops(cfg) -> float:
    """Matmul FLOPs per frame of the ViT by hand (2 x MACs), as a check on XLA's count."""
    t, w = 1 + cfg.num_patches, cfg.width
    patch_in = cfg.patch * cfg.patch * 3
    block = 2 * t * (4 * w * w) + 2 * t * (2 * cfg.mlp_ratio * w * w) + 2 * 2 * t * t * w
    last = 2 * t * (3 * w * w) + 2 * (w * w) + 2 * 2 * t * w + 2 * t * (2 * cfg.mlp_ratio * w * w)
    return 2 * cfg.num_patches * patch_in * w + (cfg.depth - 1) * block + last + 2 * t * w * cfg.embed_dim


def train_flops():
    """{label: FLOPs per env step} of the training program, from ``train_programs.flops_programs() -> {label:
    (jitted fn, args, env_steps)}``, whose programs have no loops around the per-step work (XLA's cost analysis
    counts a loop body once): the grounding forward of one step, the policy forward, one PPO minibatch update."""
    from benchmarks.train_programs import flops_programs

    out = {}
    for label, (fn, args, env_steps) in flops_programs().items():
        compiled, _ = compile_timed(fn, *args)
        flops = xla_flops(compiled)
        out[label] = None if flops is None else flops / env_steps
    return out


COMMAND = cli.Command(
    "python -m benchmarks.bench_roofline", __doc__.split("\n\n")[0],
    cli.Key("batch", cli.Int(ge=1), 64, "frames per batch of the grounding forward"),
    cli.Key("big_batch", cli.Int(ge=0), 256, "also time this batch size (0: skip)"),
    cli.Key("repeats", cli.Int(ge=1), 5, "interleaved timed runs (the median is reported)"),
    cli.Key("calls", cli.Int(ge=1), 8, "calls per timed run"),
    cli.Key("matmul", cli.Int(ge=1), 2048, "square matmul size for the peak"),
    cli.Key("matmul_calls", cli.Int(ge=1), 4, "calls per timed run of the matmuls"),
    cli.Key("chunks", cli.List(cli.Int(ge=1)), (8, 16), "also time the batch as lax.map over chunks of these sizes"),
    cli.Key("variants", cli.Bool(), True, "false: the shipped forward only (no other attention, bf16, chunks, big "
            "batch)"),
    examples=("python -m benchmarks.bench_roofline repeats=5 calls=4",
              "python -m benchmarks.bench_roofline batch=8 big_batch=0 matmul=512 variants=false"),
)


def main(argv=None):
    args = COMMAND.parse(argv)

    from copl_jax.grounding import clip
    from copl_jax.grounding.pretrained import load_pretrained
    from copl_jax.world import make

    # matmul peak
    mm = matmul_fns(args.matmul)
    mm_rates = time_interleaved({k: (f, a, fl) for k, (f, a, fl, _) in mm.items()}, args.repeats, args.matmul_calls)
    peak_label = f"matmul {args.matmul}x{args.matmul} float32"
    peak = mm_rates[peak_label]["wall_rate"]
    peak_cpu = mm_rates[peak_label]["cpu_rate"]

    # grounding forward and variants
    gparams = load_pretrained()
    env, _ = make("hunting")
    words = clip.target_embeddings(gparams, [instruction.target_word for instruction in env.instructions])
    cfg = gparams.image.config
    rng = np.random.default_rng(0)

    def inputs(b):
        rgb = jnp.asarray(rng.integers(0, 256, (b, *cfg.image_hw, 3), dtype=np.uint8))
        return rgb, jnp.asarray(rng.integers(0, len(env.instructions), (b,)), jnp.int32)

    rgb, task_id = inputs(args.batch)
    none = contextlib.nullcontext
    # label -> (tracing context, params, batch, chunk)
    variants = {f"shipped (fp32, head-major attention), {args.batch} frames": (none, gparams, args.batch, 0)}
    if args.variants:
        variants[f"jax.nn.dot_product_attention, {args.batch} frames"] = (dpa_attention, gparams, args.batch, 0)
        variants[f"bf16 params + activations, {args.batch} frames"] = (
            bf16_activations, _cast_floats(gparams, jnp.bfloat16), args.batch, 0)
        for c in args.chunks:
            if args.batch % c == 0 and c < args.batch:
                variants[f"shipped, {args.batch} frames as lax.map over chunks of {c}"] = (none, gparams, args.batch,
                                                                                           c)
        if args.big_batch:
            variants[f"shipped, {args.big_batch} frames"] = (none, gparams, args.big_batch, 0)
    fns, info = {}, {}
    reference = None
    for label, (ctx, params, b, chunk) in variants.items():
        rgb_b, tid_b = (rgb, task_id) if b == args.batch else inputs(b)
        f = grounding_forward(params, words, chunk)
        with ctx():
            compiled, times = compile_timed(f, params, rgb_b, tid_b)
        out = jax.block_until_ready(compiled(params, rgb_b, tid_b))
        flops = xla_flops(compiled)
        info[label] = dict(times, flops_per_frame=None if flops is None else flops / b, xla_memory=xla_memory(compiled))
        if reference is None:
            reference = out
        elif b == args.batch:
            info[label]["max_abs_diff_confidence"] = float(jnp.max(jnp.abs(out[1] - reference[1])))
            info[label]["reward_map_agreement"] = float(jnp.mean(out[2] == reference[2]))
        fns[label] = (compiled, (params, rgb_b, tid_b), b)
    rates = time_interleaved(fns, args.repeats, args.calls)
    base_label = next(iter(variants))
    base_flops = info[base_label]["flops_per_frame"]
    parts = part_flops(gparams, words, rgb, task_id)
    trainer = train_flops()

    for label, r in rates.items():
        # The same work in every variant: count it once, on the shipped loop-free program (XLA's cost analysis
        # would count the chunked variants' loop body once, i.e. one chunk).
        fl = base_flops
        r["gflops_wall"] = fl * r["wall_rate"] / 1e9 if fl else None
        r["gflops_cpu"] = fl * r["cpu_rate"] / 1e9 if fl else None
        r["fraction_of_peak"] = r["gflops_wall"] / (peak / 1e9) if fl else None
        r["fraction_of_peak_cpu"] = r["gflops_cpu"] / (peak_cpu / 1e9) if fl else None

    lines = [
        "# Roofline of the grounding forward", "",
        f"Machine: {machine()}. Command: `python -m benchmarks.bench_roofline batch={args.batch} big_batch="
        f"{args.big_batch} chunks={cli.show(args.chunks)} repeats={args.repeats} calls={args.calls} matmul="
        f"{args.matmul}`", "",
        f"Median of {args.repeats} interleaved runs. CPU-time x cores rates are the steadier estimate on a shared CPU.",
        "", "| matmul | GFLOP/s (wall) | GFLOP/s (CPU-time x cores) | XLA FLOPs / 2n^3 |", "|---|---|---|---|"]
    for label, (_, _, fl, xf) in mm.items():
        r = mm_rates[label]
        lines.append(f"| {label} | {r['wall_rate'] / 1e9:,.0f} | {r['cpu_rate'] / 1e9:,.0f} | "
                     f"{(xf / fl) if xf else float('nan'):.2f} |")
    lines += ["", f"Grounding forward ({cfg.image_hw[0]}x{cfg.image_hw[1]}, patch {cfg.patch}, width {cfg.width}, "
              f"depth {cfg.depth}; temporal depth {gparams.temporal.config.depth}), XLA FLOPs per frame: "
              f"**{base_flops / 1e6:,.1f} M** (ViT matmuls by hand: {analytic_vit_flops(cfg) / 1e6:,.1f} M)", "",
              "| part | MFLOP per frame | share |", "|---|---|---|"]
    total_parts = sum(v for v in parts.values() if v)
    for label, v in parts.items():
        lines.append(f"| {label} | {v / 1e6:,.1f} | {v / total_parts:.0%} |" if v else f"| {label} | n/a | |")
    lines += ["", "| variant | frames/s (wall) | frames/s (CPU x cores) | GFLOP/s (wall) | fraction of fp32 peak "
              "(wall; CPU-time) | max abs diff of confidence vs shipped | reward-map agreement | XLA temp buffer | "
              "compile s |", "|---|---|---|---|---|---|---|---|---|"]
    for label, r in rates.items():
        i = info[label]
        diff = f"{i['max_abs_diff_confidence']:.2e}" if "max_abs_diff_confidence" in i else "-"
        agree = f"{i['reward_map_agreement']:.2%}" if "reward_map_agreement" in i else "-"
        frac = (f"**{r['fraction_of_peak']:.0%}**; {r['fraction_of_peak_cpu']:.0%}" if r["fraction_of_peak"]
                is not None else "n/a")
        lines.append(f"| {label} | {r['wall_rate']:,.0f} | {r['cpu_rate']:,.0f} | "
                     f"{r['gflops_wall'] or float('nan'):,.0f} | {frac} | {diff} | {agree} | "
                     f"{fmt_bytes((i['xla_memory'] or {}).get('temp'))} | {i['lower_s'] + i['compile_s']:.1f} |")
    if trainer:
        lines += ["", "Training program, XLA FLOPs per env step (from `benchmarks.train_programs.flops_programs`):",
                  "",
                  "| program | MFLOP per env step |", "|---|---|"]
        lines += [f"| {k} | {v / 1e6:,.1f} |" if v else f"| {k} | n/a |" for k, v in trainer.items()]
    lines += ["", "Goal (issue 6): at least 35% of the measured fp32 matmul peak in the grounding forward.", ""]
    md = "\n".join(lines)
    print(md)
    write_results("roofline", {"machine": machine(), "args": dict(args), "matmul": {
        k: dict(mm_rates[k], flops_per_call=fl, xla_flops=xf) for k, (_, _, fl, xf) in mm.items()},
        "peak_fp32_flops": peak, "peak_fp32_flops_cpu": peak_cpu, "grounding": {
        k: dict(rates[k], **info[k]) for k in rates}, "flops_per_frame_parts": parts,
        "train_flops_per_env_step": trainer, "trainer_chunk": trainer_chunk()}, md)


def trainer_chunk() -> int:
    """Frames per grounding call in the trainer's rollout (at most)."""
    from copl_jax.train.rollout import GROUNDING_CHUNK

    return GROUNDING_CHUNK


if __name__ == "__main__":
    main()
