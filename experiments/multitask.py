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

import sys
from pathlib import Path

import numpy as np

from copl_jax import cli, experiment
from copl_jax.experiment import CSV_COLUMNS, PAUSE_FACTOR, ROOT, training_hours  # noqa: F401 (the tests use them)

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
COMMAND = cli.Command(
    "python experiments/multitask.py", __doc__.splitlines()[0],
    cli.Key("domain", cli.Choice(*DOMAINS), "hunting", "hunting (Table 3) or harvest (Table 4)"),
    cli.Key("methods", cli.List(cli.Choice(*CELLS), nonempty=True), tuple(CELLS), "the cells, in training order"),
    *experiment.drive_keys("~/copl_runs/multitask_DOMAIN", "experiments/results/multitask_DOMAIN",
                           "the paper's budget", "evaluation episodes per instruction", 20.0),
    examples=("python experiments/multitask.py domain=hunting",
              "python experiments/multitask.py domain=harvest methods=copl,lcrl_t seeds=0,1 max_minutes=150"),
)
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
class Cell(experiment.Cell):
    """One training run: a method (with its grounding) and a seed of a domain."""

    def __init__(self, name: str, seed: int, domain: str, runs_dir: Path, total_steps: int | None,
                 results_dir: Path | None = None):
        self.name, self.domain = name, domain
        self.method, self.grounding, self.grounding_path, self.grounding_name = CELLS[name]
        self.total_steps = total_steps
        super().__init__(f"{self.method}-{self.grounding_name}-s{seed}", seed, runs_dir, results_dir)

    def train_overrides(self) -> list[str]:
        o = [f"env={self.domain}", f"method={self.method}", "reward=focal", f"grounding={self.grounding}",
             f"seed={self.seed}"]
        if self.grounding_path:
            o.append(f"grounding.path={self.grounding_path}")
        if self.total_steps:
            o.append(f"total_steps={self.total_steps}")
        return o

    def splits(self) -> list[tuple[str, str]]:
        seen, unseen, _ = DOMAINS[self.domain]
        return [("seen", seen)] + ([] if self.method == "onehot" else [("unseen", unseen)])

    def fields(self, cfg: dict, split: str, env: str) -> dict:
        return {"table": DOMAINS[self.domain][2], "domain": self.domain, "task": env, "method": self.method,
                "reward": cfg["reward"], "grounding": self.grounding_name}


def parse_seeds(text: str) -> list[int]:
    """``2`` -> [0, 1]; ``0,2`` -> [0, 2]."""
    return experiment.parse_seeds(text, COMMAND.refuse)


def runs_dir(args) -> Path:
    return experiment.runs_home(args.runs_dir, f"multitask_{args.domain}")


def plan(args) -> list[Cell]:
    return [Cell(m, s, args.domain, runs_dir(args), args.total_steps, results_path(args))
            for s in parse_seeds(args.seeds) for m in args.methods]


def table_cells(args, cells: list[Cell]) -> list[Cell]:
    """Every cell the table shows: those planned, and every other method's and seed's run on disk (a run directory,
    or an archived copy), whatever ``methods=`` and ``seeds=`` say."""
    found = {(c.name, c.seed) for c in cells}
    homes = [runs_dir(args), results_path(args) / "runs"]
    for name, (method, _, _, grounding) in CELLS.items():
        for home in homes:
            for d in sorted(home.glob(f"{method}-{grounding}-s*")) if home.is_dir() else ():
                seed = d.name.rsplit("-s", 1)[1]
                if seed.isdigit() and (name, int(seed)) not in found:
                    found.add((name, int(seed)))
    order = list(CELLS)
    return [Cell(n, s, args.domain, runs_dir(args), args.total_steps, results_path(args))
            for n, s in sorted(found, key=lambda k: (k[1], order.index(k[0])))]


def results_path(args) -> Path:
    return Path(args.results_dir or ROOT / "experiments" / "results" / f"multitask_{args.domain}")


# ---------------------------------------------------------------------------------------------------- the table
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
                cells_txt.append(experiment.mean_std(vals))
                if n in ("copl", "lcrl_t", "lcrl_i", "onehot") and paper:
                    cells_txt.append(ref)
            label = f"*{ins}*" if ins == "average" else ins
            lines.append(f"| {label} | " + " | ".join(cells_txt) + " |")
        lines.append("")
    lines += experiment.runs_table(cells_all)
    return "\n".join(lines) + "\n"


def learning_curves(cells: list[Cell], results_dir: Path, domain: str, window: int = 20) -> Path | None:
    """Training success per instruction against env steps, one line per cell (its seeds' mean, shaded by the
    standard error); cells still training are dashed."""
    from copl_jax.world.tasks import TASKS

    names = list(dict.fromkeys(c.name for c in cells))
    panels = [(i.text, [(LABELS[n], [c for c in cells if c.name == n], f"success[{i.text}]") for n in names])
              for i in TASKS[DOMAINS[domain][0]]]
    return experiment.learning_curves(panels, results_dir / "curves.png", window)


def write_results(cells: list[Cell], results_dir: Path, domain: str, command: str) -> None:
    rows, _ = experiment.collect(cells, results_dir)
    experiment.write_csv(results_dir / "results.csv", rows, CSV_COLUMNS)
    (results_dir / "table.md").write_text(markdown_table(rows, domain, cells, command))
    learning_curves(cells, results_dir, domain)
    print((results_dir / "table.md").read_text())


# ----------------------------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    args = COMMAND.parse(argv)
    cells = plan(args)
    experiment.run_table("python experiments/multitask.py", argv, args, cells, runs_dir(args),
                         lambda command: write_results(table_cells(args, cells), results_path(args), args.domain,
                                                       command))


if __name__ == "__main__":
    main()
