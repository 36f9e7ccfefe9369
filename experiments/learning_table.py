"""Training success per bin of env steps, for runs side by side: the episode-weighted success rate of the training
episodes that ended in each bin (sum of successes / sum of episodes, over every update and seed in it).

    python experiments/learning_table.py runs/hunt_cow-copl-focal runs/hunt_cow-copl-sparse [--bin 100000]  # or CSVs
        [--names focal,sparse] [--out experiments/results/NAME.md]

Cells read "success% (episodes)". Weighting by episodes, not averaging the per-update rates, keeps updates in
which few episodes ended from counting as much as those in which many did.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path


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


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--bin", type=int, default=100_000, help="env steps per bin")
    parser.add_argument("--names", default=None, help="column names, comma-separated (default: run directories)")
    parser.add_argument("--out", default=None, help="also write the table here")
    args = parser.parse_args()
    names = args.names.split(",") if args.names else [Path(r).name for r in args.runs]
    if len(names) != len(args.runs):
        raise SystemExit(f"--names has {len(names)} names for {len(args.runs)} runs; accepted: one name per run")
    md = table(args.runs, names, args.bin)
    print(md)
    if args.out:
        Path(args.out).write_text(f"Command: `python experiments/learning_table.py {' '.join(args.runs)} --bin "
                                  f"{args.bin} --names {','.join(names)}`\n\n{md}\n")


if __name__ == "__main__":
    main()
