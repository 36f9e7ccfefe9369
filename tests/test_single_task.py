"""experiments/single_task.py on synthetic runs: cell keys and overrides, the plan's order and filters, a cell
shared by four tables, the table stage's rebuild from every run on disk, a dry run and a kept (archived) run. Nothing
here trains, evaluates or compiles: a run is the files a finished ``copl_jax.train`` + ``copl_jax.evaluate`` leave."""

from __future__ import annotations

import csv
import importlib.util
import json
import shutil
from collections import Counter
from pathlib import Path

import pytest

from copl_jax import experiment

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("experiment_single_task", ROOT / "experiments" / "single_task.py")
st = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(st)

STEPS = 7680  # 2 updates of 32 envs x 120 steps
INSTRUCTIONS = {"hunt_cow": "hunt a cow", "hunt_sheep": "hunt a sheep"}


@pytest.fixture
def no_curves(monkeypatch):
    """The curves are tested once (test_a_shared_cell_is_one_run_in_four_tables): elsewhere they cost only time."""
    monkeypatch.setattr(st, "learning_curves", lambda *a, **k: None)


def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def fake_run(cell, success: float) -> None:
    """What the trainer (2 updates, the second in a resumed process: 0.75 h), export and evaluate leave."""
    cfg = cell.config()
    (cell.dir / "checkpoints" / "2").mkdir(parents=True)
    (cell.dir / "config.json").write_text(json.dumps(cfg.to_dict()))
    _write_csv(cell.dir / "metrics.csv", [
        {"update": u + 1, "seed": cell.seed, "env_steps": (u + 1) * cfg.steps_per_update, "time_s": t, "loss": 0.1,
         "success_rate": 0.25 * (u + 1)} for u, t in enumerate([1800.0, 900.0])])
    (cell.dir / "policy.npz").write_bytes(b"params")
    (cell.dir / "policy.json").write_text(json.dumps({"sha256": f"sha-{cell.key}"}))
    _write_csv(cell.eval_file("seen"), [
        {"instruction": INSTRUCTIONS[cell.task], "seed": cell.seed, "episodes": 100, "success": success,
         "precision": 0.9, "mean_length": 200.0, "env_steps": 20000, "seconds": 1.0}])
    (cell.dir / "eval_seen.md").write_text("# eval\n")
    (cell.dir / "eval_seen.json").write_text(json.dumps({"wall_s": 180.0}))


def _args(runs: Path, results: Path) -> list[str]:
    return [f"runs_dir={runs}", f"results_dir={results}", f"total_steps={STEPS}"]


def _keys(argv: list[str]) -> list[str]:
    return [c.key for c in st.plan(st.COMMAND.parse(argv))]


def test_cell_keys_and_overrides(tmp_path):
    cells = [st.Cell("hunt_cow", "focal", 5.0, 3.0, 0, tmp_path, STEPS),
             st.Cell("hunt_cow", "focal", 0.5, 3.0, 1, tmp_path, STEPS),
             st.Cell("hunt_sheep", "focal", 5, 5, 0, tmp_path, None)]
    assert [c.key for c in cells] == ["hunt_cow-single-focal-s0", "hunt_cow-single-focal-lambda0.5-s1",
                                      "hunt_sheep-single-focal-sigma5-s0"]
    base = ["method=single", "reward=focal", "grounding=pretrained"]
    assert [c.train_overrides() for c in cells] == [
        ["env=hunt_cow", *base, "seed=0", f"total_steps={STEPS}"],
        ["env=hunt_cow", *base, "seed=1", "focal_coef=0.5", f"total_steps={STEPS}"],
        ["env=hunt_sheep", *base, "seed=0", "kernel_sigma=5"]]
    assert cells[1].overrides()[-1] == f"out_dir={tmp_path / 'hunt_cow-single-focal-lambda0.5-s1'}"
    assert (cells[1].config().focal_coef, cells[1].config().num_updates) == (0.5, 2)


def test_plan_is_seed_major_in_the_tables_column_order(capsys, tmp_path):
    keys = _keys(["table=1"])
    assert len(keys) == 2 * 16 and keys[16:] == [k[:-1] + "1" for k in keys[:16]]
    assert keys[:5] == ["hunt_cow-single-focal-s0", "hunt_sheep-single-focal-s0", "hunt_pig-single-focal-s0",
                        "hunt_chicken-single-focal-s0", "hunt_cow-single-mineclip-s0"]
    # the filters keep the table's order, not theirs
    assert _keys(["table=1", "tasks=hunt_pig,hunt_cow", "rewards=sparse,focal", "seeds=0,2"]) == [
        f"{t}-single-{r}-s{s}" for s in (0, 2) for r in ("focal", "sparse") for t in ("hunt_cow", "hunt_pig")]
    assert _keys(["table=lambda", "seeds=1"]) == [
        "hunt_cow-single-focal-s0", "hunt_sheep-single-focal-s0", "hunt_cow-single-focal-lambda0.5-s0",
        "hunt_sheep-single-focal-lambda0.5-s0", "hunt_cow-single-focal-lambda50-s0",
        "hunt_sheep-single-focal-lambda50-s0"]
    assert _keys(["table=sigma", "tasks=hunt_sheep", "seeds=1"]) == [
        "hunt_sheep-single-focal-s0", "hunt_sheep-single-focal-sigma5-s0", "hunt_sheep-single-focal-sigma2-s0"]

    with pytest.raises(SystemExit) as e:
        st.main(["table=1", "tasks=hunt_cow_double", "rewards=focal", *_args(tmp_path / "r", tmp_path / "o")])
    assert e.value.code == 2
    assert capsys.readouterr().err == (
        "error: table=1 has no cell with tasks=hunt_cow_double and rewards=focal; its tasks: hunt_cow, hunt_sheep, "
        "hunt_pig, hunt_chicken; its rewards: focal, mineclip, ndclip, sparse\n")
    with pytest.raises(SystemExit) as e:
        st.plan(st.COMMAND.parse(["table=2", "rewards=mineclip"]))
    assert e.value.code == 2
    assert ("its tasks: hunt_cow, hunt_sheep, hunt_cow_double, hunt_sheep_double; its rewards: focal, focal_raw, "
            "focal_delta, focal_nokernel") in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.fixture
def focal_runs(tmp_path):
    """hunt_cow focal: 60 / 80 % (70.0 +- 10.0); hunt_sheep focal: 40 / 80 % (60.0 +- 20.0)."""
    runs, results = tmp_path / "runs", tmp_path / "results"
    for task, rates in (("hunt_cow", (0.6, 0.8)), ("hunt_sheep", (0.4, 0.8))):
        for seed, rate in enumerate(rates):
            fake_run(st.Cell(task, "focal", 5.0, 3.0, seed, runs, STEPS), rate)
    return runs, results


def test_a_shared_cell_is_one_run_in_four_tables(focal_runs, capsys):
    runs, results = focal_runs
    st.main(["table=1", "seeds=1", "stage=table", *_args(runs, results)])
    table1 = (results / "table1.md").read_text()
    assert table1 == capsys.readouterr().out.rstrip("\n") + "\n"
    assert f"Command: `python experiments/single_task.py table=1 seeds=1 {' '.join(_args(runs, results))}`" in table1
    assert "| task | Focal | paper | MineCLIP | paper | ND_CLIP | paper | Sparse | paper |" in table1
    assert ("| hunt_cow | 70.0 ± 10.0 (n=2) | 71.3 ± 9.7 | n/a | 3.8 ± 4.8 | n/a | 3.5 ± 3.0 | n/a | 0.0 ± 0.0 |"
            in table1)
    assert "| hunt_sheep | 60.0 ± 20.0 (n=2) | 68.8 ± 25.3 | n/a | 5.3 ± 2.9 |" in table1
    assert "| hunt_pig | n/a | 58.3 ± 7.8 | n/a | 2.3 ± 1.7 |" in table1
    assert "| hunt_cow-single-focal-s1 | 7,680 | 0.75 | 0.05 | done |" in table1
    assert "| hunt_cow-single-mineclip-s0 | 0 | - | - | not started |" in table1
    assert "hunt_cow-single-mineclip-s1" not in table1  # seed 1: on disk for the focal cells only

    table2 = (results / "table2.md").read_text()
    assert "Command: `python experiments/single_task.py table=2`" in table2
    assert st.PAPER_NOTES["2"] in table2 and "they look copied from Table 1" in table2
    assert "| hunt_cow | 70.0 ± 10.0 (n=2) | 71.3 ± 9.7 | n/a | 3.8 ± 4.8 | n/a | 3.5 ± 3.0 |" in table2
    assert "| hunt_cow_double | n/a | 67.0 ± 15.0 | n/a | 14.5 ± 21.8 |" in table2
    assert "| hunt_sheep-single-focal-s0 | 7,680 | 0.75 | 0.05 | done |" in table2
    # every table lists its cells at the call's seeds, whichever table the call names: the files do not depend on
    # which table was rebuilt last
    assert "| hunt_cow-single-focal_raw-s0 | 0 | - | - | not started |" in table2
    assert "hunt_cow-single-focal_raw-s1" not in table2
    lam, sigma = (results / "lambda.md").read_text(), (results / "sigma.md").read_text()
    assert "| task | lambda = 5 | lambda = 0.5 | lambda = 50 |" in lam
    assert "| hunt_cow | 70.0 ± 10.0 (n=2) | n/a | n/a |" in lam
    assert "| hunt_sheep | 60.0 ± 20.0 (n=2) | n/a | n/a |" in lam
    assert "| task | sigma = (H/3, W/3) | sigma = (H/5, W/5) | sigma = (H/2, W/2) |" in sigma
    assert "| hunt_cow | 70.0 ± 10.0 (n=2) | n/a | n/a |" in sigma
    assert not (results / "harvest.md").exists() and not (results / "curves_harvest.png").exists()
    for name in ("table1", "table2", "lambda", "sigma"):
        assert (results / f"curves_{name}.png").read_bytes().startswith(b"\x89PNG")

    with open(results / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert st.CSV_COLUMNS == experiment.CSV_COLUMNS + ["focal_coef", "kernel_sigma"] and list(rows[0]) == st.CSV_COLUMNS
    assert Counter(r["table"] for r in rows) == {"1": 4, "2": 4, "lambda": 4, "sigma": 4}
    cow = [r for r in rows if r["table"] == "lambda" and r["task"] == "hunt_cow" and r["seed"] == "1"]
    assert cow == [{"table": "lambda", "domain": "hunting", "task": "hunt_cow", "method": "single", "reward": "focal",
                    "grounding": "pretrained", "seed": "1", "instruction": "hunt a cow", "split": "seen",
                    "episodes": "100", "success": "0.8", "precision": "0.9", "env_steps": str(STEPS),
                    "hours": "0.75", "focal_coef": "5.0", "kernel_sigma": "3.0"}]
    assert sorted(json.loads((results / "manifest.json").read_text())) == sorted(
        f"{t}-single-focal-s{s}" for t in ("hunt_cow", "hunt_sheep") for s in (0, 1))


def test_the_table_stage_rebuilds_from_every_run_whatever_rewards_says(focal_runs, capsys, no_curves):
    runs, results = focal_runs
    st.main(["table=1", "rewards=sparse", "seeds=1", "stage=table", *_args(runs, results)])
    table1 = (results / "table1.md").read_text()
    assert "Command: `python experiments/single_task.py table=1 rewards=sparse seeds=1 runs_dir=" in table1
    assert "| hunt_cow | 70.0 ± 10.0 (n=2) | 71.3 ± 9.7 |" in table1
    assert "| hunt_sheep-single-focal-s1 | 7,680 | 0.75 | 0.05 | done |" in table1
    assert "| hunt_chicken-single-sparse-s0 | 0 | - | - | not started |" in table1
    assert "| hunt_cow | 70.0 ± 10.0 (n=2) | n/a | n/a |" in (results / "lambda.md").read_text()


def test_dry_run_prints_the_commands_and_creates_nothing(tmp_path, capsys):
    runs, results = tmp_path / "runs", tmp_path / "results"
    st.main(["table=lambda", "tasks=hunt_cow", "seeds=1", "dry_run=true", *_args(runs, results)])
    head = "-m copl_jax.train env=hunt_cow method=single reward=focal grounding=pretrained seed=0"
    assert capsys.readouterr().out.splitlines() == [
        f"[train] {key}: {head}{extra} total_steps={STEPS} out_dir={runs / key} progress=false"
        for key, extra in (("hunt_cow-single-focal-s0", ""), ("hunt_cow-single-focal-lambda0.5-s0", " focal_coef=0.5"),
                           ("hunt_cow-single-focal-lambda50-s0", " focal_coef=50"))]
    assert not runs.exists() and not results.exists()


def test_a_kept_run_is_done_on_a_fresh_machine(tmp_path, capsys, monkeypatch, no_curves):
    monkeypatch.setattr(experiment, "ROOT", tmp_path)  # as if the tmp folder were the checkout
    runs, results = tmp_path / "runs", tmp_path / "results"
    fake_run(st.Cell("hunt_cow", "focal", 5.0, 3.0, 0, runs, STEPS), 0.6)
    args = ["table=1", "tasks=hunt_cow,hunt_sheep", "rewards=focal", "seeds=1", *_args(runs, results)]
    st.main(args + ["stage=table"])
    kept = results / "runs" / "hunt_cow-single-focal-s0"
    assert json.loads((kept / "config.json").read_text())["out_dir"] == "runs/hunt_cow-single-focal-s0"
    shutil.rmtree(runs)  # the results folder came with the checkout, the runs did not
    capsys.readouterr()

    st.main(args + ["dry_run=true"])
    assert capsys.readouterr().out.splitlines() == [
        "[done] hunt_cow-single-focal-s0: trained and evaluated, kept in results/runs/hunt_cow-single-focal-s0",
        (f"[train] hunt_sheep-single-focal-s0: -m copl_jax.train env=hunt_sheep method=single reward=focal "
         f"grounding=pretrained seed=0 total_steps={STEPS} out_dir={runs / 'hunt_sheep-single-focal-s0'} "
         "progress=false")]
    st.main(args + ["stage=table"])
    table1 = (results / "table1.md").read_text()
    assert "| hunt_cow | 60.0 (n=1) | 71.3 ± 9.7 |" in table1
    assert "| hunt_cow-single-focal-s0 | 7,680 | 0.75 | 0.05 | done |" in table1
    assert "| hunt_sheep-single-focal-s0 | 0 | - | - | not started |" in table1


def test_portable_paths(monkeypatch):
    monkeypatch.chdir(ROOT)
    assert experiment.portable(ROOT / "experiments" / "results") == "experiments/results"
    assert experiment.portable("experiments/results") == "experiments/results"
    assert experiment.portable(ROOT) == "."
    if not Path.home().resolve().is_relative_to(ROOT.resolve()):
        assert experiment.portable(Path.home() / "copl_runs" / "single") == "~/copl_runs/single"
        assert experiment.portable("~/copl_runs/single") == "~/copl_runs/single"
    assert experiment.portable("/nonexistent-copl-test/runs") == "/nonexistent-copl-test/runs"


def test_command_line_shows_folders_portably(monkeypatch):
    monkeypatch.chdir(ROOT)
    argv = ["table=1", f"results_dir={ROOT / 'experiments' / 'results' / 'single_task'}", "max_minutes=150",
            "runs_dir=null", "seeds=2", "stage=table"]
    assert experiment.command_line("python experiments/single_task.py", argv) == (
        "python experiments/single_task.py table=1 results_dir=experiments/results/single_task runs_dir=null seeds=2")
    assert experiment.runs_home(None, "single") == Path.home() / "copl_runs" / "single"
    assert experiment.runs_home("~/elsewhere", "single") == Path.home() / "elsewhere"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"experiment_{name}", ROOT / "experiments" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_behaviour_summary_leaves_episode_ends_out_and_the_table_pools_seeds(tmp_path, capsys):
    """behaviour.py's figures by hand on a 4-step, 2-env trajectory; a seed-less or policy-less folder is no agent,
    and no agent at all is refused naming the filters."""
    import numpy as np

    bh = _load("behaviour")
    inf = np.inf
    d = {"distance": np.array([[2.0, inf], [6.0, 4.0], [1.0, 3.0], [9.0, 8.0]]),
         "in_view": np.array([[True, False], [True, True], [True, True], [False, False]]),
         "focal": np.array([[0.5, 0.0], [0.1, 0.2], [0.9, 0.3], [0.0, 0.0]]),
         "mineclip": np.array([[0.2, 0.0], [0.3, 0.1], [0.4, 0.4], [0.0, 0.0]]),
         "done": np.array([[False, False], [False, False], [True, False], [False, False]])}
    s = bh.summarise(d)  # the step (2, 0) ends an episode: 7 steps left
    assert s["steps"] == 7 and s["episodes_ended"] == 1
    assert s["in_view"] == pytest.approx(4 / 7)
    assert s["distance_in_view"] == pytest.approx(3.5)  # median of 2, 6, 4, 3
    assert s["in_reach"] == pytest.approx(2 / 7)  # 2 and 3 (<= 3 blocks)
    assert s["focal_per_step"] == pytest.approx(1.1 / 7) and s["mineclip_per_step"] == pytest.approx(1.0 / 7)

    rows = [{"task": "hunt_cow", "reward": "mineclip", "seed": seed, **s} for seed in (0, 1)]
    table = bh.markdown(rows, "python experiments/behaviour.py")
    assert "| hunt_cow | mineclip | 2 | 57% | 3.5 | 29% | 0.157 | 0.143 | 125.0 |" in table  # 1 end per 8 steps

    runs = tmp_path / "runs"
    for name in ("hunt_cow-single-mineclip-s1", "hunt_cow-single-mineclip-s0", "hunt_cow-single-mineclip-sx",
                 "hunt_cow-single-focal-s0"):
        (runs / name).mkdir(parents=True)
        (runs / name / "policy.npz").write_bytes(b"")
    (runs / "hunt_cow-single-sparse-s0").mkdir()  # not finished: no policy
    found = bh.agents(tmp_path, ("hunt_cow",), ("focal", "mineclip", "sparse"))
    assert [(t, r, s) for t, r, s, _ in found] == [("hunt_cow", "focal", 0), ("hunt_cow", "mineclip", 0),
                                                   ("hunt_cow", "mineclip", 1)]
    with pytest.raises(SystemExit) as e:
        bh.main([f"results_dir={tmp_path}", "rewards=ndclip"])
    assert e.value.code == 2 and "rewards=ndclip" in capsys.readouterr().err


def test_behaviour_keeps_a_row_only_for_the_same_policy_played_the_same_way(tmp_path, monkeypatch, capsys):
    """A row read back from behaviour.csv is reused only when the policy's and the grounding's sha256, envs, world
    seed and the steps asked all match; the reused row comes back as numbers. Through main: a second call plays no
    agent again, a changed policy file is played again, and the CSV a call writes is one the next call reuses."""
    import numpy as np

    from copl_jax import experiment

    bh = _load("behaviour")
    row = {"task": "hunt_cow", "reward": "focal", "seed": 1, "steps": 3942, "in_view": 0.5, "distance_in_view": 2.5,
           "in_reach": 0.25, "focal_per_step": 0.04, "mineclip_per_step": 0.2, "episodes_ended": 58,
           "policy_sha256": "ab" * 32, "grounding_sha256": "ef" * 32, "envs": 20, "world_seed": 4321}
    experiment.write_csv(tmp_path / "b.csv", [row], bh.COLUMNS)
    old = experiment.read_csv(tmp_path / "b.csv")
    same = ("hunt_cow", "focal", 1, ("ab" * 32, "ef" * 32), 20, 4321, 4000)
    assert bh.reusable(old, *same) == row
    for i, other in ((2, 0), (3, ("cd" * 32, "ef" * 32)), (3, ("ab" * 32, "00" * 32)), (4, 10), (5, 0), (6, 2000),
                     (1, "sparse")):
        changed = list(same)
        changed[i] = other
        assert bh.reusable(old, *changed) is None, changed
    assert bh.reusable([{k: v for k, v in old[0].items() if k != "policy_sha256"}], *same) is None  # an older CSV

    played = []

    def fake_rows(policy, steps, envs, world_seed):  # [steps, envs], as trained_rows returns; one episode end
        played.append(policy.parent.name)
        done = np.zeros((steps, envs), bool)
        done[1, 0] = True
        return {"distance": np.full((steps, envs), 2.0), "in_view": np.ones((steps, envs), bool),
                "focal": np.full((steps, envs), 0.1), "mineclip": np.full((steps, envs), 0.2), "done": done}

    monkeypatch.setattr(bh, "trained_rows", fake_rows)
    monkeypatch.setattr(bh, "grounding_sha256", lambda policy: "ef" * 32)
    for name in ("hunt_cow-single-focal-s0", "hunt_cow-single-mineclip-s0"):
        (tmp_path / "runs" / name).mkdir(parents=True)
        (tmp_path / "runs" / name / "policy.npz").write_bytes(name.encode())
    argv = [f"results_dir={tmp_path}", "tasks=hunt_cow", "steps=100", "envs=50"]  # 2 steps per env
    bh.main(argv)
    assert played == ["hunt_cow-single-focal-s0", "hunt_cow-single-mineclip-s0"]
    first = (tmp_path / "behaviour.csv").read_text()
    bh.main(argv)
    assert len(played) == 2 and (tmp_path / "behaviour.csv").read_text() == first  # nothing played, same rows
    (tmp_path / "runs" / "hunt_cow-single-mineclip-s0" / "policy.npz").write_bytes(b"retrained")
    bh.main(argv)
    assert played[2:] == ["hunt_cow-single-mineclip-s0"]
    assert "(kept from the CSV)" in capsys.readouterr().out
