"""The training program with session 8's three code-path changes switched on one by one, in one process, timed in
turn (A B C D A B C D ...), so the ratios hold on a noisy machine. Every variant computes the same thing (the
outputs agree to float rounding); only how XLA:CPU is asked to compute it differs:

- ``chunk``: the ViT's call size from ``rollout.chunk_size`` (36 frames: 3 x 12) instead of padding the batch to
  a multiple of 16 (3 x 16, a third more frames);
- ``attention``: the head-major ``layers.attention`` instead of ``jax.nn.dot_product_attention``;
- ``unroll``: ``network.unroll`` running the non-recurrent layers over all T steps at once instead of a scan of
  whole-network steps.

    python benchmarks/bench_train_paths.py [--envs 64] [--num-steps 10] [--repeats 5] [--variants all]

Writes benchmarks/results/train_paths.{json,md} (``--out`` names the stem). The earlier paths are rebuilt here by
patching the three module-level names while each variant is traced; the trainer itself has only the new ones.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402

from common import interleaved_compiled, machine, write_results  # noqa: E402

CHANGES = ("chunk", "attention", "unroll")
# label -> the changes switched on, cumulatively in the order they were made
VARIANTS = {
    "session 7 paths": (),
    "+ chunk": ("chunk",),
    "+ chunk + attention": ("chunk", "attention"),
    "+ chunk + attention + unroll (shipped)": CHANGES,
}


def previous_unroll(net, params, hidden, inputs, starts):
    """The whole network once per step inside the scan (session 7's ``unroll``)."""

    def step(h, xs):
        x, s = xs
        h, dist, value = net.apply(params, h, x, s)
        return h, (dist, value)

    hidden, (dist, values) = jax.lax.scan(step, hidden, (inputs, starts))
    return hidden, dist, values


def padded_chunk_size(frames: int, chunk: int = 16) -> int:
    """Session 7's call size: ``chunk`` frames a call, the batch padded up to a multiple of it."""
    return frames if frames <= chunk else chunk


def patched(changes: tuple[str, ...]):
    """The (module, name, value) triples that give the training program the paths not in ``changes``."""
    import copl_jax.agent.ppo as ppo
    import copl_jax.grounding.layers as layers
    import copl_jax.train.rollout as rollout

    earlier = {
        "chunk": (rollout, "chunk_size", padded_chunk_size),
        "attention": (layers, "attention", lambda q, k, v: jax.nn.dot_product_attention(q, k, v)),
        "unroll": (ppo, "unroll", previous_unroll),
    }
    return [earlier[c] for c in CHANGES if c not in changes]


def build(trainer, runner, changes: tuple[str, ...]):
    """The jitted update (rollout + GAE + PPO epochs), traced with the earlier paths patched in; lowered here
    because tracing is where the patches act."""
    patches = patched(changes)
    saved = [(mod, name, getattr(mod, name)) for mod, name, _ in patches]
    for mod, name, value in patches:
        setattr(mod, name, value)
    try:
        lowered = jax.jit(lambda r: trainer.update_one(r)[1]["loss"]).lower(runner)
    finally:
        for mod, name, value in saved:
            setattr(mod, name, value)
    return lowered


class _Lowered:
    """Adapts an already-lowered program to ``interleaved_compiled``'s (fn with .lower) interface."""

    def __init__(self, lowered):
        self._lowered = lowered

    def lower(self, *_):
        return self._lowered


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--num-steps", type=int, default=10, help="rollout length per update (the default config: 120)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--variants", default="all", help=f"comma-separated labels or 'all': {', '.join(VARIANTS)}")
    ap.add_argument("--compile-workers", type=int, default=1)
    ap.add_argument("--out", default="train_paths")
    args = ap.parse_args(argv)
    names = list(VARIANTS) if args.variants == "all" else [v.strip() for v in args.variants.split(",")]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        raise SystemExit(f"unknown variant(s) {unknown}; accepted: {', '.join(VARIANTS)}")

    from copl_jax.train.config import run_config
    from copl_jax.train.program import Trainer

    trainer = Trainer(run_config(["env=hunting", f"num_envs={args.envs}", f"ppo.num_steps={args.num_steps}",
                                  "progress=false"]))
    runner = jax.tree.map(lambda x: x[0], trainer.init_seeds())
    env_steps = args.envs * args.num_steps
    fns = {n: (_Lowered(build(trainer, runner, VARIANTS[n])), lambda i: (runner.replace(key=jax.random.PRNGKey(i)),),
               env_steps) for n in names}
    res = interleaved_compiled(fns, repeats=args.repeats, compile_workers=args.compile_workers)
    base = res[names[0]]["rate"]
    cmd = f"python benchmarks/bench_train_paths.py --envs {args.envs} --num-steps {args.num_steps} --repeats " \
          f"{args.repeats}" + ("" if args.variants == "all" else f" --variants '{args.variants}'")
    lines = [f"# The training program, session 8's code paths one by one ({args.envs} envs x {args.num_steps} steps "
             "per update, hunting, 8 PPO epochs)", "",
             f"Machine: {machine()}. Command: `{cmd}`", "",
             f"Median of {args.repeats} interleaved runs (one PPO update a call: rollout + GAE + epochs).", "",
             f"| variant | env steps/s | x {names[0]} | runs |", "|---|---|---|---|"]
    for n in names:
        r = res[n]
        lines.append(f"| {n} | {r['rate']:,.0f} | {r['rate'] / base:.2f} | "
                     + ", ".join(f"{x:,.0f}" for x in r["runs"]) + " |")
    md = "\n".join(lines) + "\n"
    print(md)
    payload = {"machine": machine(), "command": cmd, "envs": args.envs, "num_steps": args.num_steps,
               "variants": {n: {"changes": list(VARIANTS[n]), "steps_per_s": res[n]["rate"], "runs": res[n]["runs"],
                                "compile_s": res[n]["compile_s"]} for n in names}}
    write_results(args.out, payload, md)
    return payload


if __name__ == "__main__":
    main()
