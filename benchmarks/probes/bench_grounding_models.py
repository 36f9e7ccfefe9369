"""The training program with different grounding models, in one process, timed in turn (A B A B ...), so the ratio
of a cheaper model to the shipped one holds on a noisy machine. Each model is a weights directory
(grounding.npz + manifest.json, as ``pretrain.py export=`` writes); the rest of the config is the same.

    python -m benchmarks.probes.bench_grounding_models weights=mlp2=runs/grounding_mlp2/export [envs=32]
        [num_steps=120] [repeats=3]
    python -m benchmarks.probes.bench_grounding_models --help     # every key

The shipped model (``copl_jax/grounding/assets``) is always the first variant. Writes
benchmarks/probes/results/grounding_models.{json,md} (``out=`` names the stem).
"""

from __future__ import annotations

from pathlib import Path

import jax

from benchmarks.common import PROBE_RESULTS, interleaved_compiled, machine, write_results
from copl_jax import cli


def parse_weights(text: str) -> dict[str, str]:
    """ "a=dir1,b=dir2" -> {"a": "dir1", "b": "dir2"}; ``ValueError`` (one line) for a bad item."""
    out = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        if "=" not in item:
            raise ValueError(f"weights= item {item!r}; accepted: LABEL=DIRECTORY, comma-separated")
        label, path = item.split("=", 1)
        if not (Path(path) / "manifest.json").exists():
            raise ValueError(f"weights= item {label}={path}: no manifest.json there (a pretrain.py export= "
                             "directory)")
        out[label] = path
    return out


COMMAND = cli.Command(
    "python -m benchmarks.probes.bench_grounding_models", __doc__.split("\n\n")[0],
    cli.Key("weights", cli.Str(nonempty=True),
            help="LABEL=DIRECTORY[,LABEL=DIRECTORY...]: models to time, each a pretrain.py export= directory"),
    cli.Key("envs", cli.Int(ge=1), 32, "the training program's num_envs"),
    cli.Key("num_steps", cli.Int(ge=1), 120, "rollout length per update (the default config)"),
    cli.Key("repeats", cli.Int(ge=1), 3, "interleaved timed runs (the median is reported)"),
    cli.Key("out", cli.Str(nonempty=True), "grounding_models", "stem of the results files"),
    examples=("python -m benchmarks.probes.bench_grounding_models weights=mlp2=runs/grounding_mlp2/export repeats=3",),
)


def main(argv=None) -> dict:
    args = COMMAND.parse(argv)
    try:  # a bad weights= item is refused before anything is built
        weights = parse_weights(args.weights)
    except ValueError as e:
        COMMAND.refuse(str(e))
    from copl_jax.grounding.pretrained import ASSETS, load_pretrained, read_manifest
    from copl_jax.train.config import run_config
    from copl_jax.train.program import Trainer

    models = {"shipped": str(ASSETS), **weights}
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
    cmd = (f"python -m benchmarks.probes.bench_grounding_models weights={args.weights} envs={args.envs} "
           f"num_steps={args.num_steps} repeats={args.repeats}")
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
