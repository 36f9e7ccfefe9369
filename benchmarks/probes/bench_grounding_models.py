"""The training program with different grounding models, in one process, timed in turn (A B A B ...), so the ratio
of a cheaper model to the shipped one holds on a noisy machine. Each model is a weights directory
(grounding.npz + manifest.json, as ``pretrain.py export=`` writes); the rest of the config is the same.

    python -m benchmarks.probes.bench_grounding_models --weights mlp2=runs/grounding_mlp2/export [--envs 32]
        [--num-steps 120] [--repeats 3]

The shipped model (``copl_jax/grounding/assets``) is always the first variant. Writes
benchmarks/probes/results/grounding_models.{json,md} (``--out`` names the stem).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax

from benchmarks.common import PROBE_RESULTS, interleaved_compiled, machine, write_results


def parse_weights(text: str) -> dict[str, str]:
    """ "a=dir1,b=dir2" -> {"a": "dir1", "b": "dir2"}."""
    out = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        if "=" not in item:
            raise SystemExit(f"--weights item {item!r}; accepted: LABEL=DIRECTORY, comma-separated")
        label, path = item.split("=", 1)
        if not (Path(path) / "manifest.json").exists():
            raise SystemExit(f"--weights {label}={path}: no manifest.json there (a pretrain.py export= directory)")
        out[label] = path
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", required=True, help="LABEL=DIRECTORY[,LABEL=DIRECTORY...]: models to time")
    ap.add_argument("--envs", type=int, default=32)
    ap.add_argument("--num-steps", type=int, default=120, help="rollout length per update (the default config)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="grounding_models")
    args = ap.parse_args(argv)
    from copl_jax.grounding.pretrained import ASSETS, load_pretrained, read_manifest
    from copl_jax.train.config import run_config
    from copl_jax.train.program import Trainer

    models = {"shipped": str(ASSETS), **parse_weights(args.weights)}
    cfg = run_config(["env=hunting", f"num_envs={args.envs}", f"ppo.num_steps={args.num_steps}", "progress=false"])
    fns, info = {}, {}
    for label, path in models.items():
        trainer = Trainer(cfg, grounding_params=load_pretrained(path))
        runner = jax.tree.map(lambda x: x[0], trainer.init_seeds())
        fn = jax.jit(lambda r, t=trainer: t.update_one(r)[1]["loss"])
        fns[label] = (fn, lambda i, r=runner: (r.replace(key=jax.random.PRNGKey(i)),), args.envs * args.num_steps)
        m = read_manifest(path)
        image, temporal = m["config"]["image"], m["config"]["temporal"]
        info[label] = {"path": path, "sha256": m["sha256"][:8],
                       "towers": f"patch {image['patch']}, ViT width {image['width']} depth {image['depth']} "
                                 f"mlp x{image['mlp_ratio']}, temporal mlp x{temporal['mlp_ratio']}"}
    res = interleaved_compiled(fns, repeats=args.repeats)
    base = res["shipped"]["rate"]
    cmd = (f"python -m benchmarks.probes.bench_grounding_models --weights {args.weights} --envs {args.envs} "
           f"--num-steps {args.num_steps} --repeats {args.repeats}")
    lines = [f"# The training program with each grounding model ({args.envs} envs x {args.num_steps} steps per "
             "update, hunting, 8 PPO epochs)", "", f"Machine: {machine()}. Command: `{cmd}`", "",
             f"Median of {args.repeats} interleaved runs (one PPO update a call: rollout + GAE + epochs).", "",
             "| model | towers | sha256 | env steps/s | x shipped | runs |", "|---|---|---|---|---|---|"]
    for label in models:
        r = res[label]
        lines.append(f"| {label} | {info[label]['towers']} | {info[label]['sha256']} | {r['rate']:,.0f} | "
                     f"{r['rate'] / base:.2f} | " + ", ".join(f"{x:,.0f}" for x in r["runs"]) + " |")
    md = "\n".join(lines) + "\n"
    print(md)
    payload = {"machine": machine(), "command": cmd, "envs": args.envs, "num_steps": args.num_steps,
               "models": {label: dict(info[label], steps_per_s=res[label]["rate"], runs=res[label]["runs"],
                                      compile_s=res[label]["compile_s"]) for label in models}}
    write_results(args.out, payload, md, PROBE_RESULTS)
    return payload


if __name__ == "__main__":
    main()
