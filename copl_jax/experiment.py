"""The machinery of the paper's table scripts (``experiments/multitask.py``, ``experiments/single_task.py``).

A table is a list of ``Cell`` s: one ``python -m copl_jax.train`` run each, in its own directory under a runs
folder, evaluated on fresh episodes from an exported policy file, and copied, once finished and evaluated, into the
results folder (``results/runs/<key>/``), where it stands for the run on a machine that no longer has it. ``drive``
trains, resumes and evaluates the cells in order within a time budget; ``collect`` turns the finished ones into
long-form rows; ``runs_table`` and ``learning_curves`` show them. Nothing here knows what a cell means: the
scripts say which overrides it trains with and which columns its rows carry.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import itertools
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent  # runs start here: grounding.path values are relative to it

CSV_COLUMNS = ["table", "domain", "task", "method", "reward", "grounding", "seed", "instruction", "split", "episodes",
               "success", "precision", "env_steps", "hours"]
# a gap between two updates longer than this many median updates is a stopped process (SIGSTOP, a suspended VM)
PAUSE_FACTOR = 10.0


def checkout_of(path: Path) -> Path:
    """The checkout of this project that holds ``path`` (this one, or another worktree: the nearest folder above it
    with a ``pyproject.toml`` and ``copl_jax/``), or ROOT when none does."""
    for d in path.parents:
        if (d / "pyproject.toml").is_file() and (d / "copl_jax").is_dir():
            return d
    return ROOT


def portable(path: str | Path) -> str:
    """A path as a command pasted elsewhere can use it: relative to the checkout when inside one (this one, or the
    results folder of another worktree), ``~/...`` under the home folder, else as given."""
    p = Path(path).expanduser()
    p = p if p.is_absolute() else Path.cwd() / p
    for base, shown in ((checkout_of(p.resolve()), ""), (Path.home(), "~/")):
        try:
            rel = p.resolve().relative_to(base.resolve())
        except ValueError:
            continue
        return f"{shown}{rel}" if str(rel) != "." else (shown.rstrip("/") or ".")
    return str(path)


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def write_csv(path: Path, rows: list[dict], columns: list[str]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)


def in_repo(path: str | os.PathLike) -> Path:
    """A command's output path: a relative one is taken from the repository root, wherever the command runs."""
    return Path(path) if Path(path).is_absolute() else ROOT / path


def write_report(stem: Path, rows: list[dict], columns: list[str], markdown: str) -> Path:
    """``STEM.csv`` (the rows) and ``STEM.md`` (the Markdown), the folder made if need be; returns the .md path."""
    stem.parent.mkdir(parents=True, exist_ok=True)
    write_csv(stem.with_suffix(".csv"), rows, columns)
    stem.with_suffix(".md").write_text(markdown)
    return stem.with_suffix(".md")


STAGES = ("all", "train", "eval", "table")


def drive_keys(runs: str, results: str, budget: str, episodes: str, eval_minutes: float) -> list:
    """The command-line keys every table script shares (seeds, budget, where runs and tables live, the evaluation,
    the stage); ``runs`` / ``results`` / ``budget`` say what their null defaults mean."""
    from copl_jax import cli

    return [
        cli.Key("seeds", cli.Str(nonempty=True), "2", "a count (2: seeds 0 and 1) or a list of seeds (0,2)"),
        cli.Key("total_steps", cli.Optional(cli.Int(ge=1)), None, f"env steps per run; null: {budget}"),
        cli.Key("max_minutes", cli.Optional(cli.Float(gt=0)), None, "a bound on this invocation (runs stop cleanly)"),
        cli.Key("runs_dir", cli.Optional(cli.Path()), None, f"where the runs live; null: {runs}"),
        cli.Key("results_dir", cli.Optional(cli.Path()), None, f"where the tables go; null: {results}"),
        cli.Key("episodes", cli.Int(ge=1), 100, episodes),
        cli.Key("eval_world_seed", cli.Int(ge=1), 4321, "the evaluation's terrain pool (training uses 0)"),
        cli.Key("eval_minutes", cli.Float(ge=0), eval_minutes, "start an evaluation only with this many minutes left"),
        cli.Key("stage", cli.Choice(*STAGES), "all", "train, eval, table (only rebuild the tables) or all"),
        cli.Key("dry_run", cli.Bool(), False, "print the commands, run nothing"),
        cli.Key("progress", cli.Bool(), True, "a progress bar of the training run's env steps"),
    ]


# ------------------------------------------------------------------------------------------------------ the cell
class Cell:
    """One training run of a table: ``key`` names its directory, ``overrides()`` its ``copl_jax.train`` keys
    (without ``out_dir``), ``splits()`` its evaluations as (split, env) pairs and ``fields()`` the columns its
    result rows carry beside the evaluation's. Subclasses set them; the rest is common."""

    def __init__(self, key: str, seed: int, runs_dir: Path, results_dir: Path | None = None):
        self.key, self.seed = key, seed
        self.dir = Path(runs_dir) / key
        # where a finished, evaluated run's files are kept; it stands for the run when its directory is gone
        self.archive = None if results_dir is None else Path(results_dir) / "runs" / key
        self._config = None

    # what a subclass says
    def train_overrides(self) -> list[str]:
        raise NotImplementedError

    def splits(self) -> list[tuple[str, str]]:
        raise NotImplementedError

    def fields(self, cfg: dict, split: str, env: str) -> dict:
        """The identifying columns (``table``, ``domain``, ``task``, ...) of its rows evaluated on ``env`` (split
        ``split``), from the run's config.json."""
        raise NotImplementedError

    # common
    def overrides(self) -> list[str]:
        return self.train_overrides() + [f"out_dir={self.dir}"]

    def config(self):
        if self._config is None:
            self._config = _run_config(tuple(self.overrides()))
        return self._config

    def archived(self) -> bool:
        """True when the results folder holds this cell's finished run (config, metrics, policy, evaluations) and
        its run directory is gone, as on a fresh machine: the cell is neither retrained nor re-evaluated."""
        if self.archive is None or self.dir.is_dir():
            return False
        names = ["config.json", "metrics.csv", "policy.npz"] + [f"eval_{s}.csv" for s, _ in self.splits()]
        if not all((self.archive / n).exists() for n in names):
            return False
        kept = json.loads((self.archive / "config.json").read_text())
        return kept["total_steps"] == self.config().total_steps  # another budget is another experiment

    @property
    def home(self) -> Path:
        """The directory holding the run's files: its run directory, or its archived copy."""
        return self.archive if self.archived() else self.dir

    def done_updates(self) -> int:
        if self.archived():
            return int(read_csv(self.archive / "metrics.csv")[-1]["update"])
        ckpt = self.dir / "checkpoints"
        steps = [int(p.name) for p in ckpt.iterdir() if p.name.isdigit()] if ckpt.is_dir() else []
        return max(steps, default=0)

    def finished(self) -> bool:
        return self.archived() or self.done_updates() >= self.config().num_updates

    def evaluated(self) -> bool:
        return all(self.eval_file(split).exists() for split, _ in self.splits())

    def eval_file(self, split: str) -> Path:
        return self.home / f"eval_{split}.csv"

    def status(self) -> str:
        if self.finished():
            return "done" if self.evaluated() else "trained, evaluation pending"
        cfg = self.config()
        return f"training ({100 * self.done_updates() * cfg.steps_per_update / cfg.total_steps:.0f}%)"


@contextlib.contextmanager
def lock_dir(runs_dir: Path, prog: str, dry_run: bool = False) -> Iterator[None]:
    """Hold the runs folder for one script at a time (``copl_jax.locking``); a second is refused in one line."""
    if dry_run:
        yield
        return
    from copl_jax.locking import DirectoryBusy
    from copl_jax.locking import lock_dir as _lock

    try:
        lock = _lock(runs_dir, prog)
        lock.__enter__()
    except DirectoryBusy as e:
        raise SystemExit(f"error: {e}") from None
    try:
        yield
    finally:
        lock.__exit__(None, None, None)


@functools.cache
def _run_config(overrides: tuple[str, ...]):
    """Composing a config takes Hydra ~0.5 s; a table rebuild asks for each cell's several times."""
    from copl_jax.train.config import run_config

    return run_config(list(overrides))


def parse_seeds(text: str, refuse: Callable[[str], None]) -> list[int]:
    """``2`` -> [0, 1]; ``0,2`` -> [0, 2]; anything else goes to ``refuse`` (a command's one-line refusal)."""
    try:
        seeds = [int(s) for s in text.split(",")] if "," in text else list(range(int(text)))
    except ValueError:
        seeds = []
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        refuse(f"seeds={text}; accepted: a count >= 1 (2: seeds 0 and 1) or a list of distinct seeds >= 0")
    return seeds


# --------------------------------------------------------------------------------------------- train and evaluate
def _python() -> list[str]:
    return [sys.executable]


def env_steps_logged(metrics: Path) -> int:
    """Env steps per seed in a run's metrics.csv so far (its last row), 0 before the first update."""
    if not metrics.exists():
        return 0
    rows = read_csv(metrics)
    return int(float(rows[-1]["env_steps"])) if rows else 0


def watch(proc: subprocess.Popen, cell: Cell, progress: bool, every_s: float = 15.0) -> int:
    """Wait for a cell's training process, with a bar of its env steps read from its metrics.csv (the child's own
    bar is off: its output goes to train.log)."""
    if not progress:
        return proc.wait()
    from tqdm import tqdm

    total = cell.config().num_updates * cell.config().steps_per_update
    metrics = cell.dir / "metrics.csv"
    with tqdm(total=total, initial=env_steps_logged(metrics), unit="step", unit_scale=True, desc=cell.key,
              dynamic_ncols=True) as bar:
        while proc.poll() is None:
            time.sleep(every_s)
            bar.update(max(env_steps_logged(metrics) - bar.n, 0))
    return proc.returncode


def train_cell(cell: Cell, minutes_left: float | None, dry_run: bool, progress: bool = True) -> bool:
    """Train (or resume) one cell; True when it has finished."""
    cmd = _python() + ["-m", "copl_jax.train", *cell.overrides(), "progress=false"]
    if minutes_left is not None:
        cmd.append(f"max_minutes={max(minutes_left, 0.5):.1f}")
    print(f"[train] {cell.key}: {' '.join(cmd[1:])}", flush=True)
    if dry_run:
        return False
    cell.dir.mkdir(parents=True, exist_ok=True)
    with open(cell.dir / "train.log", "a") as log:
        rc = watch(subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT), cell, progress)
    if rc != 0:
        raise SystemExit(f"error: training {cell.key} exited with {rc}; see {cell.dir / 'train.log'}")
    return cell.finished()


def evaluate_cell(cell: Cell, episodes: int, world_seed: int, dry_run: bool) -> None:
    """Export the cell's policy (once, with its sidecar ``policy.json``) and evaluate that file on each split not
    yet evaluated. The command kept in ``eval_SPLIT.json`` and the header and command of ``eval_SPLIT.md`` name the
    archived copy (``results/runs/KEY/``), so they can be pasted from the checkout."""
    from copl_jax.cli import shown_path
    from copl_jax.policy import export_policy

    policy = cell.dir / "policy.npz"
    if not dry_run and not policy.exists():
        export_policy(cell.dir, policy)
    shown = cell.archive if cell.archive is not None else cell.dir
    for split, env in cell.splits():
        if cell.eval_file(split).exists():
            continue
        out, tmp = cell.dir / f"eval_{split}", cell.dir / f"partial_eval_{split}"
        args = [f"env={env}", f"episodes={episodes}", f"world_seed={world_seed}"]
        cmd = _python() + ["-m", "copl_jax.evaluate", f"run={policy}", *args, f"out={tmp}", "progress=false"]
        print(f"[eval] {cell.key} {split}: {' '.join(cmd[1:])}", flush=True)
        if dry_run:
            continue
        t0 = time.time()
        with open(cell.dir / "eval.log", "a") as log:
            rc = subprocess.call(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        if rc != 0:
            raise SystemExit(f"error: evaluating {cell.key} on {env} exited with {rc}; see {cell.dir / 'eval.log'}")
        pasted = " ".join(["python -m copl_jax.evaluate", f"run={portable(shown / 'policy.npz')}", *args,
                           f"out={portable(shown / f'eval_{split}')}"])
        (cell.dir / f"eval_{split}.json").write_text(json.dumps(
            {"env": env, "episodes": episodes, "world_seed": world_seed, "wall_s": round(time.time() - t0, 1),
             "command": pasted}, indent=2) + "\n")
        # the report names the paths as the evaluation (run from ROOT) was given them; name the archived copy
        report = Path(f"{tmp}.md").read_text()
        for ran, kept in ((f"out={shown_path(tmp, ROOT)}", f"out={portable(shown / f'eval_{split}')}"),
                          (shown_path(policy, ROOT), portable(shown / "policy.npz"))):
            report = report.replace(ran, kept)
        Path(f"{tmp}.md").write_text(report)
        os.replace(f"{tmp}.md", f"{out}.md")
        os.replace(f"{tmp}.csv", cell.eval_file(split))  # last: its presence marks the split as done


def drive(cells: list[Cell], stage: str, max_minutes: float | None, eval_minutes: float, episodes: int,
          world_seed: int, dry_run: bool, progress: bool) -> bool:
    """Train, resume and evaluate ``cells`` in order (``stage``: all, train, eval or table, which does nothing
    here). ``max_minutes`` bounds the call: the training run in progress is told the time left and stops cleanly,
    resumable; an evaluation is only started with ``eval_minutes`` left. Returns True when time ran out."""
    if stage not in ("all", "train", "eval"):
        return False
    deadline = time.time() + 60 * max_minutes if max_minutes else None

    def minutes_left():
        return None if deadline is None else (deadline - time.time()) / 60

    for cell in cells:
        left = minutes_left()
        if left is not None and left <= 1:
            return True
        if cell.archived():
            print(f"[done] {cell.key}: trained and evaluated, kept in {portable(cell.archive)}", flush=True)
            continue
        if stage in ("all", "train") and not cell.finished() and not train_cell(cell, left, dry_run, progress):
            if not dry_run:
                return True
            continue
        if stage in ("all", "eval") and cell.finished() and not cell.evaluated():
            left = minutes_left()
            if left is not None and left < eval_minutes:
                print(f"[eval] {cell.key}: {left:.0f} min left, under eval_minutes={eval_minutes:g}; next time")
                return True
            evaluate_cell(cell, episodes, world_seed, dry_run)
    return False


# ---------------------------------------------------------------------------------------------------- the table
def run_table(prog: str, argv: list[str], args, cells: list[Cell], runs_dir: Path,
              write: Callable[[str], None]) -> None:
    """A table script's whole invocation: hold ``runs_dir``'s lock, ``drive`` the cells as ``args`` says (the drive
    keys), then ``write(command_line)`` the tables, unless it is a dry run. The table stage only reads the runs: no
    lock, and no runs folder made on a machine that has only the results."""
    with lock_dir(runs_dir, prog, dry_run=args.dry_run or args.stage == "table"):
        out_of_time = drive(cells, args.stage, args.max_minutes, args.eval_minutes, args.episodes,
                            args.eval_world_seed, args.dry_run, args.progress)
        if args.dry_run:
            return
        write(command_line(prog, argv))
    if out_of_time:
        print("stopped by max_minutes; run the same command again to go on")


def training_hours(metrics: Path) -> float:
    """Wall hours of a run from its metrics.csv: ``time_s`` restarts at each resume, so each segment adds its last
    value; a pause (a gap over ``PAUSE_FACTOR`` median updates) counts as one median update."""
    times = [float(r["time_s"]) for r in read_csv(metrics)]
    segments: list[list[float]] = []
    for i, t in enumerate(times):
        if i == 0 or t < times[i - 1]:
            segments.append([])
        segments[-1].append(t)
    gaps = [b - a for seg in segments for a, b in itertools.pairwise(seg)]
    median = float(np.median(gaps)) if gaps else 0.0
    total = sum(seg[0] + sum(g if g <= PAUSE_FACTOR * median else median for g in np.diff(seg)) for seg in segments)
    return float(total) / 3600


def archive_config(src: Path, dest: Path) -> None:
    """Copy a run's config.json with its ``out_dir`` made portable (no absolute path of this machine)."""
    cfg = json.loads(src.read_text())
    if cfg.get("out_dir"):
        cfg["out_dir"] = portable(cfg["out_dir"])
    dest.write_text(json.dumps(cfg, indent=2) + "\n")


def collect(cells: list[Cell], results_dir: Path) -> tuple[list[dict], list[Cell]]:
    """Copy every finished, evaluated run into ``results_dir/runs`` and return (long-form rows, those cells).
    ``manifest.json`` there gets each run's policy entry (sha256, bytes, update)."""
    rows, done = [], []
    manifest_path = results_dir / "manifest.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    for cell in cells:
        if not (cell.finished() and cell.evaluated()):
            continue
        if not cell.archived():
            dest = results_dir / "runs" / cell.key
            dest.mkdir(parents=True, exist_ok=True)
            names = ["metrics.csv", "policy.npz", "policy.json"] + [
                f"eval_{s}.{e}" for s, _ in cell.splits() for e in ("csv", "md", "json")]
            for name in names:
                shutil.copy2(cell.dir / name, dest / name)
            archive_config(cell.dir / "config.json", dest / "config.json")
        manifest[cell.key] = json.loads((cell.home / "policy.json").read_text())
        cfg = json.loads((cell.home / "config.json").read_text())
        hours = training_hours(cell.home / "metrics.csv")
        env_steps = cell.done_updates() * cfg["ppo"]["num_envs"] * cfg["ppo"]["num_steps"]
        for split, env in cell.splits():
            for r in read_csv(cell.eval_file(split)):
                rows.append({**cell.fields(cfg, split, env), "seed": cell.seed, "instruction": r["instruction"],
                             "split": split, "episodes": int(r["episodes"]), "success": float(r["success"]),
                             "precision": float(r["precision"]), "env_steps": env_steps, "hours": round(hours, 3)})
        done.append(cell)
    results_dir.mkdir(parents=True, exist_ok=True)
    manifest_path.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    return rows, done


def mean_std(values: list[float], scale: float = 100.0, digits: int = 1) -> str:
    """``mean ± std (n=N)`` of the finite values (population std), scaled to percent by default; n/a if none. One
    value has no spread to show, so it gets no ± at all rather than a misleading ± 0."""
    v = np.array(values, float) * scale
    v = v[np.isfinite(v)]
    if not len(v):
        return "n/a"
    spread = f" ± {v.std():.{digits}f}" if len(v) > 1 else ""
    return f"{v.mean():.{digits}f}{spread} (n={len(v)})"


def runs_table(cells: list[Cell]) -> list[str]:
    """Markdown lines: each cell's env steps, training and evaluation hours and status."""
    lines = ["## Runs", "", "| run | env steps | training hours | evaluation hours | status |", "|---|---|---|---|---|"]
    for cell in cells:
        home = cell.home
        if not home.is_dir():
            lines.append(f"| {cell.key} | 0 | - | - | not started |")
            continue
        steps = cell.done_updates() * cell.config().steps_per_update
        hours = training_hours(home / "metrics.csv") if (home / "metrics.csv").exists() else 0.0
        evals = [json.loads((home / f"eval_{s}.json").read_text())["wall_s"] for s, _ in cell.splits()
                 if (home / f"eval_{s}.json").exists()]
        lines.append(f"| {cell.key} | {steps:,} | {hours:.2f} | {sum(evals) / 3600:.2f} | {cell.status()} |")
    return lines


def learning_curves(panels: list[tuple[str, list[tuple[str, list[Cell], str]]]], out: Path, window: int = 20,
                    ylabel: str = "training success (%)") -> Path | None:
    """One panel per (title, lines); each line (label, cells, metrics column) is, per cell, a trailing mean over
    ``window`` updates of that column, then the mean over its cells, shaded by the standard error over them.
    Lines whose cells are all still training are drawn dashed, over the steps every cell has."""
    panels = [(t, [(lab, [c for c in cs if (c.home / "metrics.csv").exists()], col) for lab, cs, col in lines])
              for t, lines in panels]
    panels = [(t, [line for line in lines if line[1]]) for t, lines in panels]
    if not any(lines for _, lines in panels):
        return None
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.3), sharey=True, squeeze=False)
    xmax = 0  # one env-step axis for every panel, however far its runs have got
    colours: dict[str, str] = {}  # a line's colour follows its label, so a panel missing a line shifts no other
    for ax, (title, lines) in zip(axes[0], panels):
        for label, group, column in lines:
            curves = []
            for c in group:
                rows = read_csv(c.home / "metrics.csv")
                x = np.array([int(r["env_steps"]) for r in rows])
                y = np.array([float(r[column]) for r in rows])
                smooth = np.array([np.nanmean(y[max(0, i - window + 1):i + 1])
                                   if np.isfinite(y[max(0, i - window + 1):i + 1]).any() else np.nan
                                   for i in range(len(y))])
                curves.append((x, smooth))
            n = min(len(x) for x, _ in curves)
            x, ys = curves[0][0][:n], 100 * np.stack([s[:n] for _, s in curves])
            finished = all(c.finished() for c in group)
            text = f"{label} (n={len(group)}{'' if finished else ', training'})"
            mean = np.nanmean(ys, 0)
            colour = colours.setdefault(label, f"C{len(colours) % 10}")
            line, = ax.plot(x, mean, "-" if finished else "--", label=text, lw=1.3, color=colour)
            xmax = max(xmax, int(x[-1]) if len(x) else 0)
            if len(group) > 1:
                sem = np.nanstd(ys, 0, ddof=1) / np.sqrt(len(group))
                ax.fill_between(x, mean - sem, mean + sem, color=line.get_color(), alpha=0.2)
        ax.set_title(title)
        ax.set_xlabel("env steps")
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v / 1e6:g}M"))
        ax.grid(alpha=0.3)
    for ax in axes[0]:
        ax.set_xlim(0, max(xmax, 1))
    axes[0][0].set_ylabel(f"{ylabel}, mean of {window} updates")
    fig.tight_layout()
    labels = [ax.get_legend_handles_labels()[1] for ax in axes[0]]
    if len(panels) > 1 and all(lab == labels[0] for lab in labels):
        # the same lines in the same colours in every panel: one legend below them all, over no curve
        fig.legend(*axes[0][0].get_legend_handles_labels(), loc="upper center", bbox_to_anchor=(0.5, 0.0),
                   ncol=min(len(labels[0]), 6), fontsize=8, frameon=False)
    else:
        for ax in axes[0]:
            if ax.get_legend_handles_labels()[1]:
                ax.legend(fontsize=7, loc="upper left")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def command_line(prog: str, argv: list[str]) -> str:
    """The command a table's header shows: the script and the keys that say what was run (not how long), its
    folders as ``portable`` shows them, so the header names no path of the machine that ran it."""
    kept = [a for a in argv if not a.startswith(("max_minutes=", "stage=", "eval_minutes=", "progress="))]
    shown = []
    for arg in kept:
        key, eq, value = arg.partition("=")
        shown.append(f"{key}={portable(value)}" if eq and key.endswith("_dir") and value != "null" else arg)
    return " ".join([prog, *shown]).strip()


def runs_home(given: str | Path | None, name: str) -> Path:
    """A table's runs folder: ``given`` (a ``runs_dir=``), else ``~/copl_runs/NAME``."""
    return Path(given or Path.home() / "copl_runs" / name).expanduser()
