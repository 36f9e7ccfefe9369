"""The paper's single-task tables: the focal reward against its baselines, its variants and its settings.

    python experiments/single_task.py table=1                  # Table 1: focal, MineCLIP, ND_CLIP, sparse; 4 hunts
    python experiments/single_task.py table=1 rewards=focal seeds=2 max_minutes=150
    python experiments/single_task.py table=2                  # Table 2: Focal[raw], Focal[delta], w/o kernel
    python experiments/single_task.py table=harvest            # appendix: milk_cow, shear_sheep, chop_tree
    python experiments/single_task.py table=lambda             # appendix: lambda 0.5, 5, 50 on hunt_cow, hunt_sheep
    python experiments/single_task.py table=sigma              # appendix: sigma H/5, H/3, H/2 (W likewise)
    python experiments/single_task.py table=1 stage=table      # only rebuild every table from what exists

Every cell (task x reward x setting x seed) is an ordinary ``python -m copl_jax.train method=single`` run (the
paper's single-task agent: no task representation in the policy) in its own directory under ``runs_dir``, named
``TASK-single-REWARD[-lambdaL|-sigmaS]-sSEED``. A cell that several tables share (Table 1's focal cells are Table 2's
Focal column and the sweeps' lambda 5 / sigma H/3) is one run. The command is idempotent like
``experiments/multitask.py``: it resumes unfinished runs, skips finished ones, evaluates what has not been evaluated
and rebuilds the tables; cells are taken seed by seed (every cell's seed 0, then every cell's seed 1, ...), and within
a seed in the table's column order (Table 1: every focal cell first). A finished run is evaluated on a terrain pool no
training run uses (``eval_world_seed``), ``episodes`` episodes, from its exported policy file.

Output in ``results_dir`` (default ``experiments/results/single_task/``): one Markdown table per table (``table1.md``,
``table2.md``, ``harvest.md``, ``lambda.md``, ``sigma.md``: mean +- std over seeds with n, the paper's 4-seed figure
beside), ``curves_TABLE.png`` (training success, mean and standard error over seeds), ``results.csv`` (long form, the
multi-task tables' columns plus ``focal_coef`` and ``kernel_sigma``; ``table`` is 1, 2, harvest_single, lambda or
sigma, so a shared cell has a row per table), ``manifest.json`` (each policy's sha256) and ``runs/KEY/``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from copl_jax import cli, experiment
from copl_jax.experiment import ROOT

HUNTS = ("hunt_cow", "hunt_sheep", "hunt_pig", "hunt_chicken")
RUNS = "single"  # the runs folder under ~/copl_runs; experiments/correlation.py names the same folder
FOCAL_COEF, KERNEL_SIGMA = 5.0, 3.0  # the paper's lambda and sigma = grid / 3: no suffix in a cell's key
# table -> its cells in training order, each (task, reward, focal_coef, kernel_sigma)
TABLES = {
    "1": [(t, r, FOCAL_COEF, KERNEL_SIGMA) for r in ("focal", "mineclip", "ndclip", "sparse") for t in HUNTS],
    "2": [(t, r, FOCAL_COEF, KERNEL_SIGMA) for r in ("focal", "focal_raw", "focal_delta")
          for t in ("hunt_cow", "hunt_sheep")]
    + [(t, r, FOCAL_COEF, KERNEL_SIGMA) for r in ("focal", "focal_nokernel")
       for t in ("hunt_cow_double", "hunt_sheep_double")],
    "harvest": [(t, r, FOCAL_COEF, KERNEL_SIGMA) for r in ("focal", "mineclip", "sparse")
                for t in ("milk_cow", "shear_sheep", "chop_tree")],
    "lambda": [(t, "focal", c, KERNEL_SIGMA) for c in (5.0, 0.5, 50.0) for t in ("hunt_cow", "hunt_sheep")],
    "sigma": [(t, "focal", FOCAL_COEF, s) for s in (3.0, 5.0, 2.0) for t in ("hunt_cow", "hunt_sheep")],
}
TABLE_IDS = {"1": "1", "2": "2", "harvest": "harvest_single", "lambda": "lambda", "sigma": "sigma"}
TABLE_FILES = {"1": "table1", "2": "table2", "harvest": "harvest", "lambda": "lambda", "sigma": "sigma"}
REWARD_LABELS = {"focal": "Focal", "mineclip": "MineCLIP", "ndclip": "ND_CLIP", "sparse": "Sparse",
                 "focal_raw": "Focal[raw]", "focal_delta": "Focal[delta]", "focal_nokernel": "Focal w/o kernel"}
ALL_TASKS = tuple(dict.fromkeys(c[0] for cells in TABLES.values() for c in cells))
ALL_REWARDS = tuple(dict.fromkeys(c[1] for cells in TABLES.values() for c in cells))
CSV_COLUMNS = experiment.CSV_COLUMNS + ["focal_coef", "kernel_sigma"]

# The paper's Table 1 and Table 2 (success %, mean +- std over 4 seeds): {task: {column: (mean, std)}}
PAPER_TABLE1 = {
    "hunt_cow": {"focal": (71.3, 9.7), "mineclip": (3.8, 4.8), "ndclip": (3.5, 3.0), "sparse": (0.0, 0.0)},
    "hunt_sheep": {"focal": (68.8, 25.3), "mineclip": (5.3, 2.9), "ndclip": (28.8, 23.0), "sparse": (2.5, 3.0)},
    "hunt_pig": {"focal": (58.3, 7.8), "mineclip": (2.3, 1.7), "ndclip": (0.3, 0.5), "sparse": (0.5, 0.6)},
    "hunt_chicken": {"focal": (29.5, 10.9), "mineclip": (0.0, 0.0), "ndclip": (4.8, 1.5), "sparse": (0.5, 0.6)},
}
PAPER_TABLE2 = {
    "hunt_cow": {"focal": (71.3, 9.7), "focal_raw": (3.8, 4.8), "focal_delta": (3.5, 3.0)},
    "hunt_sheep": {"focal": (68.8, 25.3), "focal_raw": (5.3, 2.9), "focal_delta": (28.8, 23.0)},
    "hunt_cow_double": {"focal": (67.0, 15.0), "focal_nokernel": (14.5, 21.8)},
    "hunt_sheep_double": {"focal": (82.3, 3.4), "focal_nokernel": (59.8, 23.0)},
}
PAPER_NOTES = {
    "2": "The paper's [raw] and [delta] columns repeat its Table 1's MineCLIP and ND_CLIP columns digit for digit "
         "(cow 3.8 ± 4.8 / 3.5 ± 3.0, sheep 5.3 ± 2.9 / 28.8 ± 23.0): they look copied from Table 1 rather than "
         "measured, so they are shown as printed and not read as the variants' figures.",
    "harvest": "The paper gives learning curves only (its appendix figure on milk a cow, shear a sheep, chop a "
               "tree): the focal reward above MineCLIP's on milk and shear; on chop a tree both similar, 3 of 4 "
               "runs of each learning it.",
    "lambda": "The paper gives learning curves only: lambda = 5 above 0.5 and 50 on both tasks.",
    "sigma": "The paper gives learning curves only: sigma = (H/3, W/3) above H/5 and H/2 on both tasks.",
}
COMMAND = cli.Command(
    "python experiments/single_task.py", __doc__.splitlines()[0],
    cli.Key("table", cli.Choice(*TABLES), "1", "1 (Table 1), 2 (Table 2), harvest, lambda or sigma (appendix)"),
    cli.Key("tasks", cli.List(cli.Choice(*ALL_TASKS)), (), "only these of the table's tasks; empty: all"),
    cli.Key("rewards", cli.List(cli.Choice(*ALL_REWARDS)), (), "only these of the table's rewards; empty: all"),
    *experiment.drive_keys(f"~/copl_runs/{RUNS}", "experiments/results/single_task", "the paper's budget (1M)",
                           "evaluation episodes per cell", 10.0),
    examples=("python experiments/single_task.py table=1 rewards=focal seeds=2",
              "python experiments/single_task.py table=2 max_minutes=150"),
)


# ------------------------------------------------------------------------------------------------------ the plan
def _domain(task: str) -> str:
    return "hunting" if task.startswith("hunt_") else "harvest"


def cell_key(task: str, reward: str, coef: float, sigma: float, seed: int) -> str:
    suffix = ("" if coef == FOCAL_COEF else f"-lambda{coef:g}") + ("" if sigma == KERNEL_SIGMA else f"-sigma{sigma:g}")
    return f"{task}-single-{reward}{suffix}-s{seed}"


class Cell(experiment.Cell):
    """One single-task run: a task, a reward with its lambda and kernel sigma, and a seed."""

    def __init__(self, task: str, reward: str, coef: float, sigma: float, seed: int, runs_dir: Path,
                 total_steps: int | None, results_dir: Path | None = None):
        self.task, self.reward, self.coef, self.sigma = task, reward, float(coef), float(sigma)
        self.total_steps = total_steps
        super().__init__(cell_key(task, reward, self.coef, self.sigma, seed), seed, runs_dir, results_dir)

    @property
    def spec(self) -> tuple:
        return self.task, self.reward, self.coef, self.sigma

    def train_overrides(self) -> list[str]:
        o = [f"env={self.task}", "method=single", f"reward={self.reward}", "grounding=pretrained",
             f"seed={self.seed}"]
        if self.coef != FOCAL_COEF:
            o.append(f"focal_coef={self.coef:g}")
        if self.sigma != KERNEL_SIGMA:
            o.append(f"kernel_sigma={self.sigma:g}")
        if self.total_steps:
            o.append(f"total_steps={self.total_steps}")
        return o

    def splits(self) -> list[tuple[str, str]]:
        return [("seen", self.task)]

    def fields(self, cfg: dict, split: str, env: str) -> dict:
        return {"domain": _domain(self.task), "task": env, "method": "single", "reward": cfg["reward"],
                "grounding": cfg["grounding"], "focal_coef": float(cfg["focal_coef"]),
                "kernel_sigma": float(cfg["kernel_sigma"])}


def parse_seeds(text: str) -> list[int]:
    return experiment.parse_seeds(text, COMMAND.refuse)


def runs_dir(args) -> Path:
    return experiment.runs_home(args.runs_dir, RUNS)


def results_path(args) -> Path:
    return Path(args.results_dir or ROOT / "experiments" / "results" / "single_task")


def _make(args, spec: tuple, seed: int) -> Cell:
    return Cell(*spec, seed, runs_dir(args), args.total_steps, results_path(args))


def plan(args) -> list[Cell]:
    """The cells this call trains and evaluates: the table's, filtered by ``tasks=`` and ``rewards=``, seed by seed."""
    specs = [s for s in TABLES[args.table] if (not args.tasks or s[0] in args.tasks)
             and (not args.rewards or s[1] in args.rewards)]
    if not specs:
        tasks, rewards = (", ".join(dict.fromkeys(s[i] for s in TABLES[args.table])) for i in (0, 1))
        COMMAND.refuse(f"table={args.table} has no cell with tasks={','.join(args.tasks)} and rewards="
                       f"{','.join(args.rewards)}; its tasks: {tasks}; its rewards: {rewards}")
    return [_make(args, spec, seed) for seed in parse_seeds(args.seeds) for spec in specs]


def seeds_on_disk(args, spec: tuple) -> set[int]:
    """Seeds of ``spec`` that have a run directory or an archived copy."""
    found = set()
    for home in (runs_dir(args), results_path(args) / "runs"):
        prefix = cell_key(*spec, 0)[:-1]
        for d in home.glob(prefix + "*") if home.is_dir() else ():
            if d.name[len(prefix):].isdigit():
                found.add(int(d.name[len(prefix):]))
    return found


def table_cells(args, table: str, planned: list[Cell]) -> list[Cell]:
    """Every cell ``table`` shows: its specs at the seeds planned now and at every seed found on disk."""
    planned_seeds = {c.seed for c in planned}
    return [_make(args, spec, seed) for spec in TABLES[table]
            for seed in sorted(planned_seeds | seeds_on_disk(args, spec))]


# ---------------------------------------------------------------------------------------------------- the tables
def _label(table: str, spec: tuple) -> str:
    _, reward, coef, sigma = spec
    if table == "lambda":
        return f"lambda = {coef:g}"
    if table == "sigma":
        return f"sigma = (H/{sigma:g}, W/{sigma:g})"
    return REWARD_LABELS[reward]


def _paper(table: str, spec: tuple) -> str | None:
    """The paper's figure for a cell of Table 1 or 2 ('-' where it has none); None for tables without numbers."""
    task, reward = spec[:2]
    source = {"1": PAPER_TABLE1, "2": PAPER_TABLE2}.get(table)
    if source is None:
        return None
    m = source.get(task, {}).get(reward)
    return f"{m[0]:.1f} ± {m[1]:.1f}" if m else "-"


def markdown_table(table: str, rows: list[dict], cells: list[Cell], command: str) -> str:
    specs = TABLES[table]
    tasks = list(dict.fromkeys(s[0] for s in specs))
    titles = {"1": "Table 1: the focal reward against MineCLIP's reward, ND_CLIP's novelty and the sparse reward",
              "2": "Table 2: the focal reward's variants (Focal[raw], Focal[delta]) and ablation (w/o kernel)",
              "harvest": "The harvest single tasks (the paper's appendix): focal, MineCLIP and sparse rewards",
              "lambda": "The focal reward's coefficient lambda (the paper's appendix)",
              "sigma": "The Gaussian kernel's sigma (the paper's appendix)"}
    lines = [f"# Single task: {titles[table]}", "",
             f"Command: `{command}`. Each cell: success (%) on {rows[0]['episodes'] if rows else 100} fresh episodes "
             "(a terrain pool no training run used), mean ± std (population, ddof=0) over seeds, n = seeds; "
             "the single-task agent (`method=single`: no task representation in the policy), lambda = 5 and "
             "sigma = (H/3, W/3) unless the column says otherwise"
             + ("; beside each, the paper's figure (4 seeds)." if _paper(table, specs[0]) is not None else "."), ""]
    if table in PAPER_NOTES:
        lines += [PAPER_NOTES[table], ""]
    groups = [tasks] if table != "2" else [["hunt_cow", "hunt_sheep"], ["hunt_cow_double", "hunt_sheep_double"]]
    for group in groups:
        cols = list(dict.fromkeys(s[1:] for s in specs if s[0] in group))
        with_paper = _paper(table, (group[0], *cols[0])) is not None
        head = []
        for col in cols:
            head += [_label(table, (None, *col))] + (["paper"] if with_paper else [])
        lines += ["| task | " + " | ".join(head) + " |", "|---" * (1 + len(head)) + "|"]
        for task in group:
            out = []
            for col in cols:
                spec = (task, *col)
                vals = [r["success"] for r in rows if (r["task"], r["reward"], float(r["focal_coef"]),
                                                       float(r["kernel_sigma"])) == spec]
                out.append(experiment.mean_std(vals))
                if with_paper:
                    out.append(_paper(table, spec))
            lines.append(f"| {task} | " + " | ".join(out) + " |")
        lines.append("")
    lines += experiment.runs_table(cells)
    return "\n".join(lines) + "\n"


def learning_curves(table: str, cells: list[Cell], results_dir: Path, window: int = 20) -> Path | None:
    tasks = list(dict.fromkeys(s[0] for s in TABLES[table]))
    panels = []
    for task in tasks:
        lines = []
        for spec in dict.fromkeys(c.spec for c in cells if c.task == task):
            lines.append((_label(table, spec), [c for c in cells if c.spec == spec], "success_rate"))
        panels.append((task, lines))
    return experiment.learning_curves(panels, results_dir / f"curves_{TABLE_FILES[table]}.png", window)


def write_results(args, planned: list[Cell], command: str) -> None:
    """Rebuild every table from every finished run on disk, and the long-form results.csv of them all."""
    results_dir = results_path(args)
    all_rows = []
    for table in TABLES:
        cells = table_cells(args, table, planned)  # every table at this call's seeds: its unstarted cells show too
        if not any(c.home.is_dir() for c in cells):
            continue
        rows, _ = experiment.collect(cells, results_dir)
        rows = [{**r, "table": TABLE_IDS[table]} for r in rows]
        all_rows += rows
        shown = command if table == args.table else f"python experiments/single_task.py table={table}"
        (results_dir / f"{TABLE_FILES[table]}.md").write_text(markdown_table(table, rows, cells, shown))
        learning_curves(table, cells, results_dir)
        if table == args.table:
            print((results_dir / f"{TABLE_FILES[table]}.md").read_text())
    results_dir.mkdir(parents=True, exist_ok=True)
    experiment.write_csv(results_dir / "results.csv", all_rows, CSV_COLUMNS)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    args = COMMAND.parse(argv)
    cells = plan(args)
    experiment.run_table("python experiments/single_task.py", argv, args, cells, runs_dir(args),
                         lambda command: write_results(args, cells, command))


if __name__ == "__main__":
    main()
