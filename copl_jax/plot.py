"""Learning curves of one or more runs: mean and standard error over seeds, to PNG.

    python -m copl_jax.plot run=runs/hunt_cow-copl-focal[,runs/hunt_cow-copl-sparse] [out=curves.png]
        [metrics=success_rate,return_mean] [smooth=5]
    python -m copl_jax.plot --help

Each run's ``metrics.csv`` rows are grouped by env steps; a trailing moving average over ``smooth`` updates is
applied per seed before the seeds are averaged.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from copl_jax import cli

COMMAND = cli.Command(
    "python -m copl_jax.plot", __doc__.splitlines()[0],
    cli.Key("run", cli.List(cli.Path(exists="dir", what="made by python -m copl_jax.train"), nonempty=True),
            help="run directories, comma-separated; one curve each"),
    cli.Key("out", cli.Optional(cli.Path(suffixes=(".png",))), None,
            "the picture; null: RUN/curves.png of the first run"),
    cli.Key("metrics", cli.List(cli.Str(nonempty=True), nonempty=True), ("success_rate", "return_mean"),
            "metrics.csv columns, one panel each"),
    cli.Key("smooth", cli.Int(ge=1), 5, "trailing moving average over this many updates, per seed"),
    examples=("python -m copl_jax.plot run=runs/hunt_cow-copl-focal,runs/hunt_cow-copl-sparse smooth=10",),
)


def load_curves(run: str | Path, metric: str, smooth: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(env steps [U], mean [U], standard error [U], seeds) of ``metric`` over the run's seeds."""
    path = Path(run) / "metrics.csv"
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist; accepted: a run directory made by python -m copl_jax.train")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path} has no rows yet")
    if metric not in rows[0]:
        raise ValueError(f"unknown metric {metric!r}; accepted: {', '.join(k for k in rows[0] if k not in ('update', 'seed'))}")
    seeds = sorted({int(r["seed"]) for r in rows})
    steps = sorted({int(r["env_steps"]) for r in rows})
    table = np.full((len(seeds), len(steps)), np.nan)
    si, ti = {s: i for i, s in enumerate(seeds)}, {s: i for i, s in enumerate(steps)}
    for r in rows:
        table[si[int(r["seed"])], ti[int(r["env_steps"])]] = float(r[metric])
    if smooth > 1:
        kernel = np.ones(smooth)
        filled = np.nan_to_num(table)
        counts = np.convolve(np.ones(len(steps)), kernel)[:len(steps)]
        table = np.stack([np.convolve(row, kernel)[:len(steps)] / counts for row in filled])
    mean = table.mean(0)
    se = table.std(0, ddof=1) / np.sqrt(len(seeds)) if len(seeds) > 1 else np.zeros_like(mean)
    return np.asarray(steps), mean, se, len(seeds)


def plot(runs: list[str], metrics: list[str], out: str, smooth: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(metrics), figsize=(5 * len(metrics), 3.5), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        for run in runs:
            steps, mean, se, n = load_curves(run, metric, smooth)
            line, = ax.plot(steps, mean, label=f"{Path(run).name} ({n} seed{'s' if n > 1 else ''})")
            ax.fill_between(steps, mean - se, mean + se, color=line.get_color(), alpha=0.25)
        ax.set_xlabel("env steps per seed")
        ax.set_ylabel(metric)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    args = COMMAND.parse(argv)
    out = args.out or str(Path(args.run[0]) / "curves.png")
    with cli.user_errors():
        plot(list(args.run), list(args.metrics), out, args.smooth)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
