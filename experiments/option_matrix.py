"""Every method, reward and grounding option of the trainer runs: two PPO updates of each combination below on a
tiny configuration (8 x 12 frames, a random one-block grounding model, 8 envs x 10 steps), checked for finite
losses and intrinsic rewards. Not a learning result: it proves the options compose, which the unit tests cover for
only a few of them (each combination is its own XLA program, too slow to compile in the test suite).

    python experiments/option_matrix.py [only=0,3]
    python experiments/option_matrix.py --help

Writes experiments/results/option_matrix.md.
"""

from __future__ import annotations

import csv
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

from copl_jax import cli
from copl_jax.grounding.clip import GroundingConfig, init_grounding
from copl_jax.grounding.vit import ViTConfig
from copl_jax.train import Trainer, run_config
from copl_jax.train.run import train

RESULTS = Path(__file__).resolve().parent / "results"
TINY_GROUNDING = GroundingConfig(image=ViTConfig(image_hw=(8, 12), patch=4, width=16, depth=1, heads=2, embed_dim=64))
TINY = ["num_envs=8", "ppo.num_steps=10", "ppo.minibatches=2", "ppo.epochs=2", "updates_per_chunk=1",
        "world.world_size=40", "world.pool_size=2", "world.image_height=8", "world.image_width=12", "progress=false",
        "total_steps=160"]
COMBINATIONS = [
    ["env=hunting", "method=onehot", "reward=focal_delta", "grounding=oracle", "seeds=2"],
    ["env=harvest", "method=lcrl_i", "reward=mineclip"],
    ["env=hunting", "method=lcrl_t", "reward=ndclip"],
    ["env=hunt_cow", "method=single", "reward=focal_raw"],
    ["env=milk_cow", "method=copl", "reward=focal_nokernel"],
    ["env=hunting_unseen", "method=copl", "reward=sparse", "seeds=2"],
]


def run_one(overrides: list[str], gparams) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = run_config(TINY + overrides + [f"out_dir={tmp}"])
        t0 = time.time()
        out = train(cfg, trainer=Trainer(cfg, grounding_params=gparams))
        seconds = time.time() - t0
        with open(out / "metrics.csv", newline="") as f:
            rows = list(csv.DictReader(f))
    loss = np.array([float(r["loss"]) for r in rows])
    intrinsic = np.array([float(r["intrinsic_mean"]) for r in rows])
    return {"rows": len(rows), "finite": bool(np.isfinite(loss).all() and np.isfinite(intrinsic).all()),
            "loss": loss.tolist(), "intrinsic": intrinsic.tolist(), "seconds": seconds}


COMMAND = cli.Command(
    "python experiments/option_matrix.py", "Every method, reward and grounding option of the trainer runs: two PPO "
    "updates of each combination on a tiny configuration, checked for finite losses and intrinsic rewards.",
    cli.Key("only", cli.Optional(cli.List(cli.Int(ge=0, le=len(COMBINATIONS) - 1), nonempty=True)), None,
            "indices of the combinations to run, comma-separated; null: all of "
            + ", ".join(f"{i} ({' '.join(c)})" for i, c in enumerate(COMBINATIONS))),
    cli.Key("progress", cli.Bool(), True, "a progress bar over the combinations"),
    examples=("python experiments/option_matrix.py only=0,3",),
)


def main(argv: list[str] | None = None):
    from tqdm import tqdm

    args = COMMAND.parse(argv)
    picks = range(len(COMBINATIONS)) if args.only is None else list(args.only)
    gparams = init_grounding(jax.random.PRNGKey(0), TINY_GROUNDING)
    lines = ["# Option matrix: every trainer option composes (tiny config, 2 updates each)", "",
             f"Command: `python experiments/option_matrix.py`; tiny overrides: `{' '.join(TINY)}`; random one-block "
             "grounding model (8 x 12 frames), so rewards are not meaningful, only finite.", "",
             "| overrides | metric rows (updates x seeds) | finite | PPO loss per row | intrinsic reward per step | "
             "wall s (compile included) |", "|---|---|---|---|---|---|"]
    ok = True
    for i in tqdm(picks, desc="combinations", disable=not args.progress):
        r = run_one(COMBINATIONS[i], gparams)
        ok &= r["finite"]
        line = (f"| `{' '.join(COMBINATIONS[i])}` | {r['rows']} | {'yes' if r['finite'] else 'NO'} | "
                f"{', '.join(f'{v:.3g}' for v in r['loss'])} | {', '.join(f'{v:.3g}' for v in r['intrinsic'])} | "
                f"{r['seconds']:.0f} |")
        tqdm.write(line)
        lines.append(line)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "option_matrix.md").write_text("\n".join(lines) + "\n")
    if not ok:
        raise SystemExit("some combination produced a non-finite loss or reward")


if __name__ == "__main__":
    main()
