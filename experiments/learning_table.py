"""Training success per bin of env steps, for runs side by side: the episode-weighted success rate of the training
episodes that ended in each bin (sum of successes / sum of episodes, over every update and seed in it).

    python experiments/learning_table.py runs=runs/hunt_cow-copl-focal,runs/hunt_cow-copl-sparse [bin=100000]
        [names=focal,sparse] [out=experiments/results/NAME.md]             # runs: directories or metrics CSVs
    python experiments/learning_table.py --help

Cells read "success% (episodes)". Weighting by episodes, not averaging the per-update rates, keeps updates in
which few episodes ended from counting as much as those in which many did.
"""

from __future__ import annotations

import csv
from pathlib import Path

from copl_jax import cli

COMMAND = cli.Command(
    "python experiments/learning_table.py",
    "Training success per bin of env steps, runs side by side: the episode-weighted success rate of the training "
    "episodes that ended in each bin. Cells read 'success% (episodes)'.",
    cli.Key("runs", cli.List(cli.Path(exists="any", what="a run directory or its metrics.csv"), nonempty=True),
            help="the runs, comma-separated; one column each"),
    cli.Key("bin", cli.Int(ge=1), 100_000, "env steps per bin"),
    cli.Key("names", cli.Optional(cli.List(cli.Str(nonempty=True), nonempty=True)), None,
            "column names, comma-separated; null: the run directories' names"),
    cli.Key("out", cli.Optional(cli.Path(suffixes=(".md",))), None, "also write the table here"),
    examples=("python experiments/learning_table.py runs=runs/a,runs/b names=focal,sparse bin=50000",),
)


def metrics_path(run: str | Path) -> Path:
    """A run directory's metrics.csv, or a metrics CSV itself (as committed under experiments/results/)."""
    path = Path(run)
    path = path if path.is_file() else path / "metrics.csv"
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist; accepted: a run directory made by python -m copl_jax.train "
                                "or its metrics.csv")
    return path


def binned_success(run: str | Path, bin_size: int) -> dict[int, tuple[float, float]]:
    """{bin index: (successes, episodes)} of the run's metrics."""
    path = metrics_path(run)
    out: dict[int, list[float]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            # an update's episodes ended during its rollout, i.e. in (env_steps - steps_per_update, env_steps]
            b = (int(row["env_steps"]) - 1) // bin_size
            episodes = float(row["episodes"])
            cell = out.setdefault(b, [0.0, 0.0])
            cell[0] += float(row["success_rate"]) * episodes
            cell[1] += episodes
    return {b: (s, n) for b, (s, n) in out.items()}


def last_steps(run: str | Path) -> int:
    with open(metrics_path(run), newline="") as f:
        return max(int(r["env_steps"]) for r in csv.DictReader(f))


def table(runs: list[str], names: list[str], bin_size: int) -> str:
    bins = [binned_success(r, bin_size) for r in runs]
    ends = [last_steps(r) for r in runs]
    width = max(max(b) for b in bins) + 1
    lines = ["| env steps | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for i in range(width):
        lo, hi = i * bin_size, (i + 1) * bin_size
        label = f"{lo // 1000}k-{min(hi, max(ends)) // 1000}k"
        cells = []
        for b, end in zip(bins, ends):
            if i not in b or b[i][1] == 0:
                cells.append("-")
                continue
            s, n = b[i]
            partial = f", to {end // 1000}k" if lo < end < hi else ""
            cells.append(f"{100 * s / n:.1f}% ({n:.0f}{partial})")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None):
    args = COMMAND.parse(argv)
    runs = list(args.runs)
    names = list(args.names) if args.names else [Path(r).name for r in runs]
    if len(names) != len(runs):
        COMMAND.refuse(f"names= has {len(names)} names for {len(runs)} runs; accepted: one name per run")
    with cli.user_errors():
        md = table(runs, names, args.bin)
    print(md)
    if args.out:
        Path(args.out).write_text(f"Command: `python experiments/learning_table.py runs={','.join(runs)} "
                                  f"bin={args.bin} names={','.join(names)}`\n\n{md}\n")


if __name__ == "__main__":
    main()
