"""The paper's multi-task tables: COPL against LCRL[t], LCRL[i] and One-Hot, and zero-shot on unseen targets.

    python experiments/multitask.py domain=hunting                 # Table 3: train, evaluate, tabulate every cell
    python experiments/multitask.py domain=harvest                 # Table 4
    python experiments/multitask.py domain=hunting methods=copl,lcrl_t seeds=2 max_minutes=150
    python experiments/multitask.py domain=hunting stage=table     # only rebuild the table from what exists

Every cell (method x seed) is an ordinary ``python -m copl_jax.train`` run in its own directory under ``runs_dir``.
The command is idempotent: run it again and it resumes unfinished runs (a checkpoint every few minutes), skips
finished ones, evaluates what has not been evaluated and rebuilds the table from everything that exists. Cells are
taken seed by seed (every method's seed 0, then every method's seed 1, ...), so no cell gets a third seed before
every cell has two. ``max_minutes`` bounds this whole invocation: the training run in progress is told the time
left and stops cleanly, resumable; an evaluation is only started with ``eval_minutes`` left.

A finished run is evaluated on a terrain pool no training run uses (``eval_world_seed``), ``episodes`` per
instruction, on the domain's training instructions (split ``seen``) and its unseen ones (``unseen``; not for
One-Hot, whose task index has no entry for them). Its policy (agent parameters, float16) is exported first and the
evaluation runs on that file, so re-evaluating the committed file reproduces the table.

Methods (cells): copl, lcrl_t, lcrl_i, onehot (the paper's four, all with the focal reward), copl_oracle (COPL on
ground-truth confidence maps: what the learned grounding costs) and copl_early (COPL on an early, much weaker
grounding model, sha256 d0e4e5aa: ``experiments/assets/grounding_early/``, whose ``evaluation.md`` gives its
detection on today's world: 68% / 65% of RL-seen / unseen objects against the shipped model's 87% / 97%).

Output in ``results_dir`` (default ``experiments/results/multitask_<domain>/``): ``table.md`` (mean +- std over
seeds, n in every cell, the paper's figures beside), ``results.csv`` (long form: one row per run and instruction),
``curves.png`` (training success per instruction), ``manifest.json`` (sha256 of every policy) and
``runs/<cell>-s<seed>/`` (config.json, metrics.csv, eval_seen.csv, eval_unseen.csv, policy.npz).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from copl_jax import cli

ROOT = Path(__file__).resolve().parent.parent  # runs start here: grounding.path values are relative to it

DOMAINS = {"hunting": ("hunting", "hunting_unseen", "table3"), "harvest": ("harvest", "harvest_unseen", "table4")}
# cell -> (method, grounding config group, grounding.path relative to the checkout, grounding's name in the tables)
CELLS = {
    "copl": ("copl", "pretrained", None, "pretrained"),
    "lcrl_t": ("lcrl_t", "pretrained", None, "pretrained"),
    "lcrl_i": ("lcrl_i", "pretrained", None, "pretrained"),
    "onehot": ("onehot", "pretrained", None, "pretrained"),
    "copl_oracle": ("copl", "oracle", None, "oracle"),
    "copl_early": ("copl", "pretrained", "experiments/assets/grounding_early", "early"),
}
LABELS = {"copl": "COPL", "lcrl_t": "LCRL[t]", "lcrl_i": "LCRL[i]", "onehot": "One-Hot",
          "copl_oracle": "COPL, oracle maps", "copl_early": "COPL, early grounding"}
STAGES = ("all", "train", "eval", "table")
COMMAND = cli.Command(
    "python experiments/multitask.py", __doc__.splitlines()[0],
    cli.Key("domain", cli.Choice(*DOMAINS), "hunting", "hunting (Table 3) or harvest (Table 4)"),
    cli.Key("methods", cli.List(cli.Choice(*CELLS), nonempty=True), tuple(CELLS), "the cells, in training order"),
    cli.Key("seeds", cli.Str(nonempty=True), "2", "a count (2: seeds 0 and 1) or a list of seeds (0,2)"),
    cli.Key("total_steps", cli.Optional(cli.Int(ge=1)), None, "env steps per run; null: the paper's budget"),
    cli.Key("max_minutes", cli.Optional(cli.Float(gt=0)), None, "a bound on this invocation (runs stop cleanly)"),
    cli.Key("runs_dir", cli.Optional(cli.Path()), None, "where the runs live; null: ~/copl_runs/multitask_DOMAIN"),
    cli.Key("results_dir", cli.Optional(cli.Path()), None,
            "where the tables go; null: experiments/results/multitask_DOMAIN"),
    cli.Key("episodes", cli.Int(ge=1), 100, "evaluation episodes per instruction"),
    cli.Key("eval_world_seed", cli.Int(ge=1), 4321, "the evaluation's terrain pool (training uses 0)"),
    cli.Key("eval_minutes", cli.Float(ge=0), 20.0, "start an evaluation only with this many minutes left"),
    cli.Key("stage", cli.Choice(*STAGES), "all", "train, eval, table (only rebuild it) or all"),
    cli.Key("dry_run", cli.Bool(), False, "print the commands, run nothing"),
    cli.Key("progress", cli.Bool(), True, "a progress bar of the training run's env steps"),
    examples=("python experiments/multitask.py domain=hunting",
              "python experiments/multitask.py domain=harvest methods=copl,lcrl_t seeds=0,1 max_minutes=150"),
)
CSV_COLUMNS = ["table", "domain", "task", "method", "reward", "grounding", "seed", "instruction", "split", "episodes",
               "success", "precision", "env_steps", "hours"]

# The paper's Tables 3-4 and 8-9 (success / precision %, mean and std over 4 seeds): {instruction: {method: (m, s)}}.
PAPER_SUCCESS = {
    "hunt a cow": {"copl": (55.5, 13.6), "lcrl_t": (18.8, 22.2), "lcrl_i": (12.8, 8.5), "onehot": (23.0, 20.3)},
    "hunt a sheep": {"copl": (60.0, 3.9), "lcrl_t": (31.8, 25.2), "lcrl_i": (24.3, 17.7), "onehot": (31.0, 12.7)},
    "hunt a pig": {"copl": (50.5, 18.4), "lcrl_t": (8.8, 5.8), "lcrl_i": (17.0, 15.9), "onehot": (3.3, 1.0)},
    "hunt a chicken": {"copl": (34.0, 3.2), "lcrl_t": (7.3, 8.8), "lcrl_i": (10.3, 4.9), "onehot": (11.5, 7.9)},
    "hunt a llama": {"copl": (48.8, 6.5), "lcrl_t": (14.5, 10.4), "lcrl_i": (24.5, 12.7)},
    "hunt a horse": {"copl": (49.0, 5.5), "lcrl_t": (2.5, 1.3), "lcrl_i": (5.5, 4.7)},
    "hunt a spider": {"copl": (54.5, 12.7), "lcrl_t": (9.8, 3.5), "lcrl_i": (18.3, 12.0)},
    "hunt a mushroom cow": {"copl": (40.3, 11.2), "lcrl_t": (19.3, 20.5), "lcrl_i": (0.0, 0.0)},
    "milk a cow": {"copl": (77.0, 3.9), "lcrl_t": (68.0, 4.6), "lcrl_i": (73.5, 11.7), "onehot": (69.5, 5.0)},
    "shear a sheep": {"copl": (55.5, 5.7), "lcrl_t": (54.5, 13.0), "lcrl_i": (53.0, 6.4), "onehot": (55.0, 9.3)},
    "harvest a flower": {"copl": (85.5, 7.7), "lcrl_t": (86.5, 5.3), "lcrl_i": (81.5, 6.5), "onehot": (80.3, 6.8)},
    "harvest leaves": {"copl": (84.5, 4.0), "lcrl_t": (83.7, 2.5), "lcrl_i": (73.7, 5.9), "onehot": (74.0, 5.9)},
    "harvest water": {"copl": (46.5, 12.7), "lcrl_t": (25.8, 10.3), "lcrl_i": (25.8, 3.3)},
    "shear a mushroom cow": {"copl": (38.8, 7.5), "lcrl_t": (29.0, 6.2), "lcrl_i": (31.3, 3.1)},
    "collect sand": {"copl": (24.0, 8.4), "lcrl_t": (2.5, 2.9), "lcrl_i": (3.5, 4.5)},
    "collect dirt": {"copl": (54.0, 24.2), "lcrl_t": (9.5, 9.5), "lcrl_i": (18.3, 21.2)},
}
PAPER_AVERAGE = {  # the paper's own "Avg." rows
    ("hunting", "seen"): {"copl": (50.0, 8.9), "lcrl_t": (16.6, 13.3), "lcrl_i": (16.1, 8.8), "onehot": (17.2, 7.9)},
    ("hunting", "unseen"): {"copl": (48.1, 6.6), "lcrl_t": (11.5, 7.6), "lcrl_i": (12.1, 4.9)},
    ("harvest", "seen"): {"copl": (75.6, 3.2), "lcrl_t": (73.2, 5.2), "lcrl_i": (70.4, 2.0), "onehot": (69.7, 2.5)},
    ("harvest", "unseen"): {"copl": (40.8, 8.3), "lcrl_t": (16.7, 4.3), "lcrl_i": (19.7, 6.3)},
}
PAPER_PRECISION = {
    "hunt a llama": {"copl": (88.8, 7.5), "lcrl_t": (43.3, 13.5), "lcrl_i": (55.8, 16.7)},
    "hunt a horse": {"copl": (89.8, 7.5), "lcrl_t": (13.3, 2.2), "lcrl_i": (14.8, 11.2)},
    "hunt a spider": {"copl": (96.8, 1.9), "lcrl_t": (47.0, 33.0), "lcrl_i": (56.5, 40.0)},
    "hunt a mushroom cow": {"copl": (97.0, 2.0), "lcrl_t": (69.0, 26.9), "lcrl_i": (0.0, 0.0)},
    "harvest water": {"copl": (55.8, 11.9), "lcrl_t": (31.8, 11.6), "lcrl_i": (28.5, 3.0)},
    "shear a mushroom cow": {"copl": (74.8, 10.5), "lcrl_t": (56.3, 8.2), "lcrl_i": (48.8, 9.1)},
    "collect sand": {"copl": (70.5, 31.2), "lcrl_t": (10.5, 12.6), "lcrl_i": (14.3, 10.9)},
    "collect dirt": {"copl": (95.3, 2.6), "lcrl_t": (57.8, 43.1), "lcrl_i": (60.8, 23.5)},
}
PAPER_PRECISION_AVERAGE = {("hunting", "unseen"): {"copl": (93.1, 3.4), "lcrl_t": (41.5, 3.8), "lcrl_i": (42.3, 2.1)},
                           ("harvest", "unseen"): {"copl": (74.1, 10.4), "lcrl_t": (39.3, 16.4),
                                                   "lcrl_i": (38.1, 7.3)}}


# ------------------------------------------------------------------------------------------------------ the plan
class Cell:
    """One training run: a method (with its grounding) and a seed of a domain."""

    def __init__(self, name: str, seed: int, domain: str, runs_dir: Path, total_steps: int | None,
                 results_dir: Path | None = None):
        self.name, self.seed, self.domain = name, seed, domain
        self.method, self.grounding, self.grounding_path, self.grounding_name = CELLS[name]
        self.dir = runs_dir / f"{self.method}-{self.grounding_name}-s{seed}"
        self.total_steps = total_steps
        # where a finished, evaluated run's files are kept; it stands for the run when its directory is gone
        self.archive = None if results_dir is None else results_dir / "runs" / self.key
        self._config = None

    @property
    def key(self) -> str:
        return f"{self.method}-{self.grounding_name}-s{self.seed}"

    def overrides(self) -> list[str]:
        o = [f"env={self.domain}", f"method={self.method}", "reward=focal", f"grounding={self.grounding}",
             f"seed={self.seed}", f"out_dir={self.dir}"]
        if self.grounding_path:
            o.append(f"grounding.path={self.grounding_path}")
        if self.total_steps:
            o.append(f"total_steps={self.total_steps}")
        return o

    def config(self):
        from copl_jax.train.config import run_config

        if self._config is None:
            self._config = run_config(self.overrides())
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
            return int(_read_csv(self.archive / "metrics.csv")[-1]["update"])
        ckpt = self.dir / "checkpoints"
        steps = [int(p.name) for p in ckpt.iterdir() if p.name.isdigit()] if ckpt.is_dir() else []
        return max(steps, default=0)

    def finished(self) -> bool:
        return self.archived() or self.done_updates() >= self.config().num_updates

    def splits(self) -> list[tuple[str, str]]:
        seen, unseen, _ = DOMAINS[self.domain]
        return [("seen", seen)] + ([] if self.method == "onehot" else [("unseen", unseen)])

    def evaluated(self) -> bool:
        return all(self.eval_file(split).exists() for split, _ in self.splits())

    def eval_file(self, split: str) -> Path:
        return self.home / f"eval_{split}.csv"


def parse_seeds(text: str) -> list[int]:
    """``2`` -> [0, 1]; ``0,2`` -> [0, 2]."""
    try:
        seeds = [int(s) for s in text.split(",")] if "," in text else list(range(int(text)))
    except ValueError:
        seeds = []
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        COMMAND.refuse(f"seeds={text}; accepted: a count >= 1 (2: seeds 0 and 1) or a list of distinct seeds >= 0")
    return seeds


def plan(args) -> list[Cell]:
    domain = args.domain
    runs_dir = Path(args.runs_dir or Path.home() / "copl_runs" / f"multitask_{domain}").expanduser()
    return [Cell(m, s, domain, runs_dir, args.total_steps, results_path(args)) for s in parse_seeds(args.seeds)
            for m in args.methods]


def results_path(args) -> Path:
    return Path(args.results_dir or ROOT / "experiments" / "results" / f"multitask_{args.domain}")


# --------------------------------------------------------------------------------------------- train and evaluate
def _python() -> list[str]:
    return [sys.executable]


def env_steps_logged(metrics: Path) -> int:
    """Env steps per seed in a run's metrics.csv so far (its last row), 0 before the first update."""
    if not metrics.exists():
        return 0
    with open(metrics, newline="") as f:
        rows = list(csv.DictReader(f))
    return int(float(rows[-1]["env_steps"])) if rows else 0


def watch(proc: subprocess.Popen, cell: Cell, progress: bool, every_s: float = 15.0) -> int:
    """Wait for a cell's training process, with a bar of its env steps read from its metrics.csv (the child's own
    bar is off: its output goes to train.log)."""
    if not progress:
        return proc.wait()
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
    from copl_jax.policy import export_policy

    policy = cell.dir / "policy.npz"
    if not dry_run and not policy.exists():
        entry = export_policy(cell.dir, policy)
        (cell.dir / "policy.json").write_text(json.dumps(entry, indent=2) + "\n")
    for split, env in cell.splits():
        if cell.eval_file(split).exists():
            continue
        out, tmp = cell.dir / f"eval_{split}", cell.dir / f"partial_eval_{split}"
        cmd = _python() + ["-m", "copl_jax.evaluate", f"run={policy}", f"env={env}", f"episodes={episodes}",
                           f"world_seed={world_seed}", f"out={tmp}", "progress=false"]
        print(f"[eval] {cell.key} {split}: {' '.join(cmd[1:])}", flush=True)
        if dry_run:
            continue
        t0 = time.time()
        with open(cell.dir / "eval.log", "a") as log:
            rc = subprocess.call(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        if rc != 0:
            raise SystemExit(f"error: evaluating {cell.key} on {env} exited with {rc}; see {cell.dir / 'eval.log'}")
        (cell.dir / f"eval_{split}.json").write_text(json.dumps(
            {"env": env, "episodes": episodes, "world_seed": world_seed, "wall_s": round(time.time() - t0, 1),
             "command": " ".join(["python"] + cmd[1:]).replace(str(tmp), str(out))}, indent=2) + "\n")
        os.replace(f"{tmp}.md", f"{out}.md")
        os.replace(f"{tmp}.csv", cell.eval_file(split))  # last: its presence marks the split as done


# ---------------------------------------------------------------------------------------------------- the table
# a gap between two updates longer than this many median updates is a stopped process (SIGSTOP, a suspended VM)
PAUSE_FACTOR = 10.0


def training_hours(metrics: Path) -> float:
    """Wall hours of a run from its metrics.csv: ``time_s`` restarts at each resume, so each segment adds its last
    value; a pause (a gap over ``PAUSE_FACTOR`` median updates) counts as one median update."""
    with open(metrics, newline="") as f:
        times = [float(r["time_s"]) for r in csv.DictReader(f)]
    segments: list[list[float]] = []
    for i, t in enumerate(times):
        if i == 0 or t < times[i - 1]:
            segments.append([])
        segments[-1].append(t)
    gaps = [b - a for seg in segments for a, b in zip(seg, seg[1:])]
    median = float(np.median(gaps)) if gaps else 0.0
    total = sum(seg[0] + sum(g if g <= PAUSE_FACTOR * median else median for g in np.diff(seg)) for seg in segments)
    return float(total) / 3600


def _read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def collect(cells: list[Cell], results_dir: Path) -> tuple[list[dict], list[Cell]]:
    """Copy every finished, evaluated run into ``results_dir/runs`` and return (long-form rows, those cells)."""
    rows, done = [], []
    manifest_path = results_dir / "manifest.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    for cell in cells:
        if not (cell.finished() and cell.evaluated()):
            continue
        if not cell.archived():
            dest = results_dir / "runs" / cell.key
            dest.mkdir(parents=True, exist_ok=True)
            names = ["config.json", "metrics.csv", "policy.npz", "policy.json"] + [
                f"eval_{s}.{e}" for s, _ in cell.splits() for e in ("csv", "md", "json")]
            for name in names:
                shutil.copy2(cell.dir / name, dest / name)
        manifest[cell.key] = json.loads((cell.home / "policy.json").read_text())
        cfg = json.loads((cell.home / "config.json").read_text())
        hours = training_hours(cell.home / "metrics.csv")
        env_steps = cell.done_updates() * cfg["ppo"]["num_envs"] * cfg["ppo"]["num_steps"]
        for split, env in cell.splits():
            for r in _read_csv(cell.eval_file(split)):
                rows.append({"table": DOMAINS[cell.domain][2], "domain": cell.domain, "task": env,
                             "method": cell.method, "reward": cfg["reward"], "grounding": cell.grounding_name,
                             "seed": cell.seed, "instruction": r["instruction"], "split": split,
                             "episodes": int(r["episodes"]), "success": float(r["success"]),
                             "precision": float(r["precision"]), "env_steps": env_steps, "hours": round(hours, 3)})
        done.append(cell)
    results_dir.mkdir(parents=True, exist_ok=True)
    manifest_path.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    return rows, done


def _mean_std(values: list[float]) -> str:
    v = np.array(values, float) * 100
    v = v[np.isfinite(v)]
    if not len(v):
        return "n/a"
    return f"{v.mean():.1f} ± {v.std():.1f} (n={len(v)})"


def _paper(table: dict, key, cell_name: str) -> str:
    m = table.get(key, {}).get(cell_name)
    return f"{m[0]:.1f} ± {m[1]:.1f}" if m else "-"


def _cell_name(row: dict) -> str:
    for name, (method, _, _, grounding) in CELLS.items():
        if method == row["method"] and grounding == row["grounding"]:
            return name
    raise KeyError(row["method"], row["grounding"])


def markdown_table(rows: list[dict], domain: str, cells_all: list[Cell], command: str) -> str:
    names = [n for n in CELLS if any(_cell_name(r) == n for r in rows)]
    seen_env, unseen_env, table = DOMAINS[domain]
    lines = [f"# Multi-task {domain}: COPL against the language baselines, zero-shot on unseen targets "
             f"(the paper's {'Table 3' if table == 'table3' else 'Table 4'})", "",
             f"Command: `{command}`. Each cell: mean ± std (population, ddof=0) over seeds of the per-seed rate on "
             "100 fresh episodes per instruction (a terrain pool no training run used), n = seeds; beside it the "
             "paper's figure (4 seeds). All methods use the focal reward. Training hours: the wall time of the "
             "progress each run kept (its metrics.csv), not counting updates lost to a stop between checkpoints, "
             f"nor a paused process (a gap over {PAUSE_FACTOR:g} median updates counts as one).", ""]
    for metric, split, title, paper, paper_avg in (
            ("success", "seen", f"Success (%) on the training instructions (`{seen_env}`)", PAPER_SUCCESS,
             PAPER_AVERAGE),
            ("success", "unseen", f"Success (%) on unseen targets (`{unseen_env}`), zero-shot", PAPER_SUCCESS,
             PAPER_AVERAGE),
            ("precision", "unseen", f"Precision (%) on unseen targets (`{unseen_env}`)", PAPER_PRECISION,
             PAPER_PRECISION_AVERAGE),
            ("precision", "seen", f"Precision (%) on the training instructions (`{seen_env}`)", {}, {})):
        part = [r for r in rows if r["split"] == split]
        cols = [n for n in names if any(_cell_name(r) == n for r in part)]
        if not cols:
            continue
        lines += [f"## {title}", "", "| instruction | " + " | ".join(
            f"{LABELS[n]} | paper" if n in ("copl", "lcrl_t", "lcrl_i", "onehot") and paper else LABELS[n]
            for n in cols) + " |", "|---" * (1 + sum(2 if n in ("copl", "lcrl_t", "lcrl_i", "onehot") and paper
                                                    else 1 for n in cols)) + "|"]
        instructions = list(dict.fromkeys(r["instruction"] for r in part))
        for ins in instructions + ["average"]:
            cells_txt = []
            for n in cols:
                mine = [r for r in part if _cell_name(r) == n]
                if ins == "average":  # per seed, the mean over instructions; then mean and std over seeds
                    by_seed: dict[int, list[float]] = {}
                    for r in mine:
                        by_seed.setdefault(r["seed"], []).append(r[metric])
                    vals = [np.nanmean(v) if np.isfinite(v).any() else np.nan for v in by_seed.values()]
                    ref = _paper(paper_avg, (domain, split), n)
                else:
                    vals = [r[metric] for r in mine if r["instruction"] == ins]
                    ref = _paper(paper, ins, n)
                cells_txt.append(_mean_std(vals))
                if n in ("copl", "lcrl_t", "lcrl_i", "onehot") and paper:
                    cells_txt.append(ref)
            label = f"*{ins}*" if ins == "average" else ins
            lines.append(f"| {label} | " + " | ".join(cells_txt) + " |")
        lines.append("")
    lines += ["## Runs", "", "| run | env steps | training hours | evaluation hours | status |", "|---|---|---|---|---|"]
    for cell in cells_all:
        home = cell.home
        if not home.is_dir():
            lines.append(f"| {cell.key} | 0 | - | - | not started |")
            continue
        cfg = cell.config()
        steps = cell.done_updates() * cfg.steps_per_update
        hours = training_hours(home / "metrics.csv") if (home / "metrics.csv").exists() else 0.0
        evals = [json.loads((home / f"eval_{s}.json").read_text())["wall_s"] for s, _ in cell.splits()
                 if (home / f"eval_{s}.json").exists()]
        status = ("done" if cell.finished() and cell.evaluated() else "trained, evaluation pending"
                  if cell.finished() else f"training ({100 * steps / cfg.total_steps:.0f}%)")
        lines.append(f"| {cell.key} | {steps:,} | {hours:.2f} | {sum(evals) / 3600:.2f} | {status} |")
    return "\n".join(lines) + "\n"


def learning_curves(cells: list[Cell], results_dir: Path, domain: str, window: int = 20) -> Path | None:
    """Training success per instruction against env steps: per seed a trailing mean over ``window`` updates, then
    the mean over seeds (shaded: min to max). Cells still training are drawn dashed, over the steps they have."""
    cells = [c for c in cells if (c.home / "metrics.csv").exists()]
    if not cells:
        return None
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from copl_jax.world.tasks import TASKS

    instructions = [i.text for i in TASKS[DOMAINS[domain][0]]]
    fig, axes = plt.subplots(1, len(instructions), figsize=(4 * len(instructions), 3.3), sharey=True)
    by_name: dict[tuple[str, bool], list[Cell]] = {}
    for c in cells:
        by_name.setdefault((c.name, c.finished()), []).append(c)
    for ax, ins in zip(axes, instructions):
        for (name, finished), group in by_name.items():
            curves = []
            for c in group:
                rows = _read_csv(c.home / "metrics.csv")
                x = np.array([int(r["env_steps"]) for r in rows])
                y = np.array([float(r[f"success[{ins}]"]) for r in rows])
                smooth = np.array([np.nanmean(y[max(0, i - window + 1):i + 1])
                                   if np.isfinite(y[max(0, i - window + 1):i + 1]).any() else np.nan
                                   for i in range(len(y))])
                curves.append((x, smooth))
            n = min(len(x) for x, _ in curves)
            x, ys = curves[0][0][:n], np.stack([s[:n] for _, s in curves])
            label = f"{LABELS[name]} (n={len(group)}{'' if finished else ', training'})"
            line, = ax.plot(x, 100 * np.nanmean(ys, 0), "-" if finished else "--", label=label, lw=1.3)
            if len(group) > 1:
                ax.fill_between(x, 100 * np.nanmin(ys, 0), 100 * np.nanmax(ys, 0), color=line.get_color(), alpha=0.15)
        ax.set_title(ins)
        ax.set_xlabel("env steps")
        ax.xaxis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v / 1e6:g}M"))
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"training success (%), mean of {window} updates")
    axes[-1].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    out = results_dir / "curves.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def write_results(cells: list[Cell], results_dir: Path, domain: str, command: str) -> None:
    rows, done = collect(cells, results_dir)
    with open(results_dir / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        w.writeheader()
        w.writerows(rows)
    (results_dir / "table.md").write_text(markdown_table(rows, domain, cells, command))
    learning_curves(cells, results_dir, domain)
    print((results_dir / "table.md").read_text())


# ----------------------------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    args = COMMAND.parse(argv)
    cells = plan(args)
    domain, stage = args.domain, args.stage
    deadline = time.time() + 60 * args.max_minutes if args.max_minutes else None
    results_dir = results_path(args)
    minutes_left = (lambda: None if deadline is None else (deadline - time.time()) / 60)  # noqa: E731
    out_of_time = False
    if stage in ("all", "train", "eval"):
        for cell in cells:
            left = minutes_left()
            if left is not None and left <= 1:
                out_of_time = True
                break
            if cell.archived():
                print(f"[done] {cell.key}: trained and evaluated, kept in {cell.archive}", flush=True)
                continue
            if stage in ("all", "train") and not cell.finished():
                if not train_cell(cell, left, args.dry_run, args.progress):
                    out_of_time = not args.dry_run
                    if out_of_time:
                        break
                    continue
            if stage in ("all", "eval") and cell.finished() and not cell.evaluated():
                left = minutes_left()
                if left is not None and left < args.eval_minutes:
                    print(f"[eval] {cell.key}: {left:.0f} min left, under eval_minutes={args.eval_minutes:g}; "
                          "next time")
                    out_of_time = True
                    break
                evaluate_cell(cell, args.episodes, args.eval_world_seed, args.dry_run)
    if args.dry_run:
        return
    command = "python experiments/multitask.py " + " ".join(a for a in argv if not a.startswith(
        ("max_minutes=", "stage=", "eval_minutes=", "progress=")))
    write_results(cells, results_dir, domain, command.strip())
    if out_of_time:
        print("stopped by max_minutes; run the same command again to go on")


if __name__ == "__main__":
    main()
