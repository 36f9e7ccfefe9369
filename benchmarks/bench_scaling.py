"""How cost grows: env steps/s and memory against env count, resolution (1x, 2x, 4x pixels), ViT width/depth and
world size, one factor at a time from the default (64 envs, 40x64, the shipped ViT, 64 x 64 world).

    python -m benchmarks.bench_scaling [factors=envs,resolution,vit,world] [stage=grounding] [repeats=3]
    python -m benchmarks.bench_scaling --help     # every key

Env count, resolution and world size time a whole stage of bench_stages.py (``stage=``: world, render or
grounding = world + render + grounding forward; random policy, auto-reset, task set hunting). At 2x and 4x pixels
the grounding stage keeps the shipped ViT's 4-pixel patches (so tokens grow with pixels; a frame whose size is not
a multiple of 4 is zero-padded at the bottom/right) and fresh weights; the table beside it also times the
grounding forward alone for the configs of ``VIT_CONFIGS`` and for same-grid alternatives. ViT width/depth time
the grounding forward alone (fresh weights, random frames, ``vit_batch=`` frames a call): its cost is
independent of the world, and that keeps each point's compile to seconds. Every group is timed interleaved with
its own default point, so each row's ratio to the default holds on a noisy machine. Memory as in bench_stages.py
(``memory=xla`` | ``memory=rss``). Writes benchmarks/results/scaling.{json,md}.
"""

from __future__ import annotations

import dataclasses
import os
import sys

if "memory=rss" in sys.argv or any(a.startswith("measure_one=") for a in sys.argv):
    # peak-memory children beside a parent: on a GPU neither may grab 75% of the device up front
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.bench_stages import BUILDERS, grounding_rollout, load_grounding, scan_steps  # noqa: E402
from benchmarks.common import (child_measure, compile_note, interleaved_compiled, key_args, machine,  # noqa: E402
                               max_rss_bytes, memory_cell, memory_in_subprocess, print_child_result, timing_keys,
                               write_results)
from copl_jax import cli  # noqa: E402
from copl_jax.grounding.vit import DEFAULT_VIT, VIT_CONFIGS, ViTConfig  # noqa: E402
from copl_jax.world.env import CONFIG_KEYS  # noqa: E402

BASE = {"envs": 64, "resolution": "1x", "world": 64}
MODULE = "benchmarks.bench_scaling"  # what memory=rss runs again, once per configuration
RESOLUTIONS = {"1x": (40, 64), "2x": (56, 90), "4x": (80, 128)}  # as bench_render.py


def padded(hw, patch):
    return tuple(-(-x // patch) * patch for x in hw)


def parse_vit(spec: str) -> ViTConfig:
    """A VIT_CONFIGS name, or 'WIDTHxDEPTH[/pPATCH][@HxW]': the default ViT (40x64, 4-pixel patches) with that
    width, depth, patch and input size, e.g. '128x4', '96x3/p8', '96x3@80x128' (4x pixels, 4-pixel patches)."""
    if spec in VIT_CONFIGS:
        return VIT_CONFIGS[spec]
    spec, _, hw = spec.partition("@")
    size, _, patch = spec.partition("/p")
    width, depth = map(int, size.split("x"))
    heads = DEFAULT_VIT.heads if width % DEFAULT_VIT.heads == 0 else 1
    image_hw = tuple(map(int, hw.split("x"))) if hw else DEFAULT_VIT.image_hw
    return dataclasses.replace(DEFAULT_VIT, width=width, depth=depth, heads=heads, image_hw=image_hw,
                               patch=int(patch) if patch else DEFAULT_VIT.patch)


# ------------------------------------------------------------------------------------------------- builders
def stage_point(stage: str, envs: int, resolution: str, world: int, args):
    """(jitted fn, args_fn, env steps per call) for one env/resolution/world point of ``stage``."""
    steps = scan_steps(envs, args.env_steps, args.min_steps, args.max_steps)
    h, w = RESOLUTIONS[resolution]
    make_kw = {}  # defaults left implicit: the default points are then the very programs of bench_stages.py
    if world != BASE["world"]:
        make_kw["world_size"] = world
    if (h, w) != RESOLUTIONS["1x"]:
        make_kw.update(image_height=h, image_width=w)
    if stage == "grounding" and (h, w) != DEFAULT_VIT.image_hw:
        hw = padded((h, w), DEFAULT_VIT.patch)
        vit = dataclasses.replace(DEFAULT_VIT, image_hw=hw)
        fn = grounding_rollout(envs, steps, vit_config=vit, pad_to=hw if hw != (h, w) else None, **make_kw)
    else:
        fn = BUILDERS[stage](envs, steps, **make_kw)
    return fn, key_args, envs * steps


def vit_point(vit: ViTConfig, batch: int):
    """(jitted fn, args_fn, frames per call): the grounding forward alone on random frames, fresh weights."""
    from copl_jax.grounding import clip
    from copl_jax.grounding.confidence import denoise

    gparams = load_grounding(vit)
    words = clip.target_embeddings(gparams, ["cow", "sheep", "pig", "chicken"])
    rng = np.random.default_rng(0)
    rgb = jnp.asarray(rng.integers(0, 256, (batch, *vit.image_hw, 3), dtype=np.uint8))
    task_id = jnp.asarray(rng.integers(0, 4, (batch,)), jnp.int32)

    @jax.jit
    def forward(params, rgb, task_id):
        image_emb, patch_emb = clip.encode_frames(params, rgb)
        maps = jax.vmap(clip.task_confidence_maps, in_axes=(0, None, 0))(patch_emb, words, task_id)
        return image_emb.sum() + maps.confidence.sum() + denoise(*maps).sum()

    return forward, lambda i: (gparams, rgb, task_id), batch


def vit_label(vit: ViTConfig) -> str:
    name = next((k for k, v in VIT_CONFIGS.items() if v == vit), None)
    grid = "x".join(map(str, vit.grid))
    return (f"ViT {vit.image_hw[0]}x{vit.image_hw[1]}/p{vit.patch} width {vit.width} depth {vit.depth} "
            f"({grid} grid{', ' + name if name else ''})")


def groups(args) -> dict:
    """factor -> {label: spec}; a spec is ('stage', envs, resolution, world) or ('vit', ViTConfig)."""
    base = ("stage", BASE["envs"], BASE["resolution"], BASE["world"])
    base_label = f"{args.stage} @ {BASE['envs']} envs, 1x 40x64, world 64 (default)"
    out = {}
    factors = args.factors
    if "envs" in factors:
        g = {base_label: base}
        for n in args.envs:
            if n != BASE["envs"]:
                g[f"{args.stage} @ {n} envs"] = ("stage", n, "1x", BASE["world"])
        out["envs"] = g
    if "resolution" in factors:
        g = {base_label: base}
        for r in args.resolutions:
            if r != "1x":
                h, w = RESOLUTIONS[r]
                note = ""
                if args.stage == "grounding":
                    ph, pw = padded((h, w), DEFAULT_VIT.patch)
                    note = f", ViT p{DEFAULT_VIT.patch} on {ph}x{pw} ({ph // 4}x{pw // 4} grid)"
                g[f"{args.stage} @ {r} {h}x{w}{note}"] = ("stage", BASE["envs"], r, BASE["world"])
        out["resolution"] = g
    if "world" in factors:
        g = {base_label: base}
        for s in args.world_sizes:
            if s != BASE["world"]:
                g[f"{args.stage} @ world {s}x{s}"] = ("stage", BASE["envs"], "1x", s)
        out["world"] = g
    if "vit" in factors:
        vits = [DEFAULT_VIT] + [parse_vit(s) for s in args.vits if s]
        g = {}
        for v in vits:
            g[vit_label(v) + (" (default)" if v == DEFAULT_VIT else "")] = ("vit", v)
        out["vit"] = g
    return out


def build(spec, args):
    if spec[0] == "vit":
        return vit_point(spec[1], args.vit_batch)
    return stage_point(args.stage, *spec[1:], args)


def find_spec(label: str, args):
    for g in groups(args).values():
        if label in g:
            return g[label]
    raise KeyError(label)


def child_args(args) -> list[str]:
    """The keys a memory=rss child needs beside its ``measure_one=LABEL`` (what ``groups`` builds its labels from)."""
    return [f"{k}={cli.show(args[k])}" for k in ("stage", "factors", "envs", "resolutions", "world_sizes", "vits",
                                                  "vit_batch", "env_steps", "min_steps", "max_steps")]


WORLD_SIZE = next(k.type for k in CONFIG_KEYS if k.name == "world_size")  # what make(world_size=) accepts
FACTORS = ("envs", "resolution", "vit", "world")
COMMAND = cli.Command(
    "python -m benchmarks.bench_scaling", __doc__.split("\n\n")[0],
    cli.Key("factors", cli.List(cli.Choice(*FACTORS), nonempty=True), FACTORS, "the tables, one factor each"),
    cli.Key("stage", cli.Choice("world", "render", "grounding"), "grounding",
            "the stage of bench_stages.py the envs, resolution and world tables time"),
    cli.Key("envs", cli.List(cli.Int(ge=1)), (16, 64, 256, 1024), "env counts (factor envs)"),
    cli.Key("resolutions", cli.List(cli.Choice(*RESOLUTIONS)), ("1x", "2x", "4x"),
            "pixels against the default 40x64 (factor resolution): 1x 40x64, 2x 56x90, 4x 80x128"),
    cli.Key("world_sizes", cli.List(WORLD_SIZE), (48, 64, 128), "columns along x and z (factor world)"),
    cli.Key("vits", cli.List(cli.Str()), ("64x2", "128x3", "96x6", "192x3", "96x3/p8", "96x3@56x92", "96x3@80x128",
                                          "80x128/p8"),
            "extra ViTs (factor vit): 'WIDTHxDEPTH[/pPATCH][@HxW]' (default 40x64/p4), or VIT_CONFIGS names"),
    cli.Key("vit_batch", cli.Int(ge=1), 64, "frames per call of the grounding forward (factor vit)"),
    *timing_keys("group"),
    cli.Key("measure_one", cli.Optional(cli.Str()), None,
            "internal: the child process of memory=rss measures this one configuration (a row label)"),
    examples=("python -m benchmarks.bench_scaling factors=envs,vit stage=render envs=64,256",
              "python -m benchmarks.bench_scaling factors=vit vits=64x2,96x3/p8 vit_batch=32"),
)


def main(argv=None):
    args = COMMAND.parse(argv)

    if args.measure_one:
        rss0 = max_rss_bytes()
        fn, args_fn, _ = build(find_spec(args.measure_one, args), args)
        print_child_result(child_measure(fn, args_fn, rss0))
        return

    built, results, first_compile = {}, {}, {}
    for factor, g in groups(args).items():
        fns = {}
        for label, spec in g.items():
            if spec not in built:  # the default point is built (traced) once and shared by the groups
                built[spec] = build(spec, args)
            fns[label] = built[spec]
        rows = interleaved_compiled(fns, args.repeats, args.min_call_s, args.compile_workers)
        for label, spec in g.items():  # a program shared with an earlier group: keep its first compile figures
            if spec in first_compile:
                rows[label].update(first_compile[spec], shared_with_earlier_group=True)
            else:
                first_compile[spec] = {k: rows[label][k] for k in ("lower_s", "compile_s", "cache_hit", "first_call_s")}
        base = next(iter(rows.values()))["rate"]
        for label, r in rows.items():
            r["x_default"] = r["rate"] / base
            if args.memory == "rss":
                r["subprocess"] = memory_in_subprocess(MODULE, label, child_args(args))
        results[factor] = rows

    mem_head = "peak RSS, fresh process (device peak)" if args.memory == "rss" else "XLA memory (args+out+temp)"
    command = "python -m benchmarks.bench_scaling " + " ".join(
        f"{k}={cli.show(v)}" for k, v in args.items() if k != "measure_one")
    lines = ["# How cost grows", "", f"Machine: {machine()}. Command: `{command}`", "",
             f"Median of {args.repeats} interleaved runs per group; each group is timed with its own default point."
             + (f" Programs XLA-compiled {args.compile_workers} at a time (each compile time measured beside the "
                "others)." if args.compile_workers > 1 else "")]
    titles = {"envs": "Env count", "resolution": "Resolution", "world": "World size",
              "vit": f"ViT width / depth (grounding forward alone, {args.vit_batch} frames a call, fresh weights)"}
    for factor, rows in results.items():
        unit = "frames/s" if factor == "vit" else "env steps/s"
        per_what = "frame" if factor == "vit" else "call (loop bodies once)"
        lines += ["", f"## {titles[factor]}", "", f"| configuration | {unit} | x default | runs | compile s "
                  f"(trace+lower, XLA) | MFLOP per {per_what} | {mem_head} |",
                  "|---|---|---|---|---|---|---|"]
        for label, r in rows.items():
            runs = ", ".join(f"{x:,.0f}" for x in r["runs"])
            mem = memory_cell(r, args.memory)
            per = r["units_per_call"] if factor == "vit" else 1
            flops = f"{r['flops'] / per / 1e6:,.1f}" if r["flops"] else "n/a"
            lines.append(f"| {label} | {r['rate']:,.0f} | {r['x_default']:.2f} | {runs} | {compile_note(r)} | "
                         f"{flops} | {mem} |")
    md = "\n".join(lines) + "\n"
    print(md)
    write_results("scaling", {"machine": machine(), "args": dict(args), "results": results}, md)


if __name__ == "__main__":
    main()
