"""Matmul throughput by operand type at the grounding ViT's shapes: is a narrower type a speed lever here?

The ViT's matmuls take [frames x 161 tokens, 96] activations (the trainer's calls hold 12 frames: 1,932 rows) into
its q/k/v/out projections (96 -> 96) and its MLP (96 -> 384 -> 96). Each shape runs as

- ``fp32``: float32 operands (what the trainer runs);
- ``bf16``: bfloat16 operands, float32 result;
- ``int8``: int8 operands, int32 result (the hardware's best case: both sides already quantised);
- ``int8 + quantise``: float32 activations quantised to int8 inside the program (one per-tensor scale), int8
  weights, the int32 result scaled back: what an int8 grounding forward would pay per matmul.

Rates are operations per second (2 x M x K x N per call), median of interleaved runs; the last column is the
best narrow type against fp32 in the same run. A probe, not part of the suite (docs/performance.md).

    python -m benchmarks.probes.bench_matmul_dtypes [rows=1932] [repeats=5] [min_call_s=0.2]
    python -m benchmarks.probes.bench_matmul_dtypes --help     # every key

Writes benchmarks/probes/results/matmul_dtypes.{json,md}.
"""

from __future__ import annotations

import sys

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.common import PROBE_RESULTS, interleaved_compiled, machine, write_results
from copl_jax import cli

# (K, N) of the ViT's matmuls at width 96, MLP ratio 4; plus a square one for the roofline's kind of peak.
SHAPES = {"q/k/v/out 96 -> 96": (96, 96), "MLP in 96 -> 384": (96, 384), "MLP out 384 -> 96": (384, 96)}
PEAK_SHAPE = ("square 2048", 2048, 2048, 2048)


def _dot_f32(x, w):
    return x @ w


def _dot_bf16(x, w):
    return jax.lax.dot(x, w, preferred_element_type=jnp.float32)


def _dot_int8(x, w):
    return jax.lax.dot(x, w, preferred_element_type=jnp.int32)


def _dot_int8_quantise(x, w, w_scale):
    scale = jnp.maximum(jnp.max(jnp.abs(x)), 1e-12) / 127.0
    xq = jnp.clip(jnp.round(x / scale), -127, 127).astype(jnp.int8)
    return jax.lax.dot(xq, w, preferred_element_type=jnp.int32).astype(jnp.float32) * (scale * w_scale)


def variants(m: int, k: int, n: int, seed: int = 0) -> tuple[dict, dict]:
    """(label -> (jitted fn, args_fn, operations per call), label -> factor that turns its product into the fp32
    product's units) for one [m, k] x [k, n] shape."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((m, k), dtype=np.float32)
    w = rng.standard_normal((k, n), dtype=np.float32) / np.sqrt(k)
    x_scale, w_scale = float(np.abs(x).max() / 127.0), float(np.abs(w).max() / 127.0)  # per-tensor int8 scales
    xq = np.clip(np.round(x / x_scale), -127, 127).astype(np.int8)
    wq = np.clip(np.round(w / w_scale), -127, 127).astype(np.int8)
    ops = 2 * m * k * n
    args = {
        "fp32": (_dot_f32, (x, w)),
        "bf16": (_dot_bf16, (x.astype(jnp.bfloat16), w.astype(jnp.bfloat16))),
        "int8": (_dot_int8, (xq, wq)),
        "int8 + quantise": (_dot_int8_quantise, (x, wq, np.float32(w_scale))),
    }
    fns = {}
    for label, (fn, a) in args.items():
        dev = jax.device_put(a)
        fns[label] = (jax.jit(fn), lambda i, dev=dev: dev, ops)
    return fns, {"int8": x_scale * w_scale}  # the others come out in fp32 units already


def relative_errors(fns: dict, rescale: dict) -> dict:
    """label -> ||product - fp32 product|| / ||fp32 product||, so the table says what each narrow type costs in
    accuracy beside what it buys in speed."""
    ref = np.asarray(fns["fp32"][0](*fns["fp32"][1](0)), np.float64)
    out = {}
    for label, (fn, args_fn, _) in fns.items():
        got = np.asarray(fn(*args_fn(0)), np.float64) * rescale.get(label, 1.0)
        out[label] = float(np.linalg.norm(got - ref) / np.linalg.norm(ref))
    return out


COMMAND = cli.Command(
    "python -m benchmarks.probes.bench_matmul_dtypes", __doc__.split("\n\n")[0],
    cli.Key("rows", cli.Int(ge=1), 1932, "M: frames x tokens per call (default 12 x 161)"),
    cli.Key("repeats", cli.Int(ge=1), 5, "interleaved timed runs (the median is reported)"),
    cli.Key("min_call_s", cli.Float(ge=0), 0.2, "repeat a call until a timed run lasts this long"),
    cli.Key("peak", cli.Bool(), True, "false: skip the 2048 x 2048 x 2048 shape"),
    cli.Key("out", cli.Str(nonempty=True), "matmul_dtypes", "stem of the results files"),
    notes="The variants and the table: the module docstring of benchmarks/probes/bench_matmul_dtypes.py.",
    examples=("python -m benchmarks.probes.bench_matmul_dtypes rows=1932 repeats=5",),
)


def main(argv=None) -> dict:
    args = COMMAND.parse(argv)
    shapes = [(name, args.rows, k, n) for name, (k, n) in SHAPES.items()]
    if args.peak:
        shapes.append(PEAK_SHAPE)
    rows = []
    for name, m, k, n in shapes:
        fns, rescale = variants(m, k, n)
        errors = relative_errors(fns, rescale)
        res = interleaved_compiled(fns, repeats=args.repeats, min_call_s=args.min_call_s)
        rates = {label: r["rate"] / 1e9 for label, r in res.items()}
        best = max((label for label in rates if label != "fp32"), key=rates.get)
        rows.append({"shape": name, "m": m, "k": k, "n": n, "gops": rates,
                     "runs_gops": {label: [x / 1e9 for x in r["runs"]] for label, r in res.items()},
                     "relative_error": errors, "best_narrow": best,
                     "best_narrow_vs_fp32": rates[best] / rates["fp32"]})
        print(f"{name:20s} " + "  ".join(f"{label} {v:6.1f}" for label, v in rates.items()), flush=True)
    labels = list(rows[0]["gops"])
    command = "python -m benchmarks.probes.bench_matmul_dtypes " + " ".join(argv if argv is not None else sys.argv[1:])
    md = ["## Matmul throughput by operand type\n", f"Machine: {machine()}. Command: `{command.strip()}`\n",
          f"GOP/s (2 x M x K x N per call), median of {args.repeats} interleaved runs.\n",
          "| shape | M x K x N | " + " | ".join(labels) + " | best narrow type / fp32 | relative error: "
          + ", ".join(label for label in labels if label != "fp32") + " |",
          "|---|---|" + "---|" * len(labels) + "---|---|"]
    for r in rows:
        md.append(f"| {r['shape']} | {r['m']} x {r['k']} x {r['n']} | "
                  + " | ".join(f"{r['gops'][label]:.1f}" for label in labels)
                  + f" | {r['best_narrow_vs_fp32']:.2f}x ({r['best_narrow']}) | "
                  + ", ".join(f"{r['relative_error'][label]:.1e}" for label in labels if label != "fp32") + " |")
    markdown = "\n".join(md) + "\n"
    print(markdown)
    payload = {"machine": machine(), "command": command.strip(), "rows": rows}
    write_results(args.out, payload, markdown, PROBE_RESULTS)
    return payload


if __name__ == "__main__":
    main()
