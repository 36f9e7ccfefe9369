"""experiments/multitask.py on synthetic runs: seeds, training hours across a resume, the table, results.csv,
manifest and copied files from finished and evaluated cells, partial cells' status, and a dry run. Nothing here
trains, evaluates or compiles: a run is the files a finished ``copl_jax.train`` + ``copl_jax.evaluate`` leave."""

from __future__ import annotations

import csv
import importlib.util
import json
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("experiment_multitask", ROOT / "experiments" / "multitask.py")
mt = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(mt)

SEEN = ["hunt a cow", "hunt a sheep", "hunt a pig", "hunt a chicken"]  # TASKS["hunting"]
UNSEEN = ["hunt a mushroom cow", "hunt a spider", "hunt a llama", "hunt a horse"]  # TASKS["hunting_unseen"]
STEPS = 7680  # 2 updates of 32 envs x 120 steps


def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def fake_run(cell, updates: int, success: dict | None = None) -> None:
    """What the trainer leaves after ``updates`` updates (time_s restarts once: a resume) and, with ``success``
    ({split: {instruction: rate}}), what export + evaluate leave."""
    cfg = cell.config()
    (cell.dir / "checkpoints" / str(updates)).mkdir(parents=True)
    (cell.dir / "config.json").write_text(json.dumps(cfg.to_dict()))
    times = [1800.0, 900.0][:updates]  # the second update ran in a resumed process: 0.75 h in all
    _write_csv(cell.dir / "metrics.csv", [
        {"update": u + 1, "seed": cell.seed, "env_steps": (u + 1) * cfg.steps_per_update, "time_s": times[u],
         "loss": 0.1, "success_rate": 0.5, **{f"success[{ins}]": 0.5 for ins in SEEN}} for u in range(updates)])
    if success is None:
        return
    (cell.dir / "policy.npz").write_bytes(b"params")
    (cell.dir / "policy.json").write_text(json.dumps({"sha256": f"sha-{cell.key}"}))
    for split, rates in success.items():
        _write_csv(cell.eval_file(split), [
            {"instruction": ins, "seed": cell.seed, "episodes": 100, "success": s, "precision": 0.9,
             "mean_length": 200.0, "env_steps": 20000, "seconds": 1.0} for ins, s in rates.items()])
        (cell.dir / f"eval_{split}.md").write_text("# eval\n")
        (cell.dir / f"eval_{split}.json").write_text(json.dumps({"wall_s": 90.0}))


def rates(cow: float, rest: float) -> dict:
    return {"seen": {ins: cow if ins == "hunt a cow" else rest for ins in SEEN},
            "unseen": {ins: rest for ins in UNSEEN}}


@pytest.fixture
def cells(tmp_path):
    return {(m, s): mt.Cell(m, s, "hunting", tmp_path / "runs", STEPS) for s in (0, 1) for m in ("copl", "lcrl_t")}


def test_parse_seeds(capsys):
    assert mt.parse_seeds("2") == [0, 1]
    assert mt.parse_seeds("0,2") == [0, 2]
    for bad in ("0,0", "-1", "x", "0", "1,"):
        with pytest.raises(SystemExit) as e:
            mt.parse_seeds(bad)
        assert e.value.code == 2
        assert f"error: seeds={bad}; accepted: a count >= 1" in capsys.readouterr().err


def test_mean_std_by_hand():
    """Population std in percent; non-finite values left out; one value shows no spread; none is n/a."""
    from copl_jax.experiment import mean_std

    assert mean_std([0.5, 0.7]) == "60.0 ± 10.0 (n=2)"
    assert mean_std([0.2, float("nan"), 0.4, 0.9]) == "50.0 ± 29.4 (n=3)"  # std of 20, 40, 90: sqrt(2600/3)
    assert mean_std([0.333]) == "33.3 (n=1)"
    assert mean_std([float("nan")]) == "n/a" and mean_std([]) == "n/a"
    assert mean_std([-0.7, -0.9], scale=1, digits=3) == "-0.800 ± 0.100 (n=2)"


def test_training_hours_sums_segments_across_a_resume(tmp_path):
    _write_csv(tmp_path / "metrics.csv", [{"env_steps": i, "time_s": t} for i, t in enumerate([10, 20, 30, 5, 15])])
    assert mt.training_hours(tmp_path / "metrics.csv") == pytest.approx((30 + 15) / 3600)
    # a process stopped for 500 s between updates 3 and 4 (median update 10 s): counted as one update
    _write_csv(tmp_path / "metrics.csv", [{"env_steps": i, "time_s": t} for i, t in enumerate([10, 20, 30, 530, 540,
                                                                                               5, 15])])
    assert mt.training_hours(tmp_path / "metrics.csv") == pytest.approx((540 - 500 + 10 + 15) / 3600)


def test_table_from_finished_runs(cells, tmp_path, capsys):
    assert cells["copl", 0].config().num_updates == 2
    for (m, s), cell in cells.items():  # COPL: cow 50 / 70 %, the rest 10 / 30 %; LCRL[t]: 0 / 20 % everywhere
        fake_run(cell, 2, rates(0.5, 0.1) if (m, s) == ("copl", 0) else rates(0.7, 0.3) if m == "copl"
                 else rates(0.2 * s, 0.2 * s))
    results = tmp_path / "results"
    mt.write_results(list(cells.values()), results, "hunting", "cmd")

    with open(results / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["table", "domain", "task", "method", "reward", "grounding", "seed", "instruction",
                             "split", "episodes", "success", "precision", "env_steps", "hours"]
    assert len(rows) == 4 * 8  # runs x (4 seen + 4 unseen instructions)
    cow = [r for r in rows if r["method"] == "copl" and r["seed"] == "1" and r["instruction"] == "hunt a cow"]
    assert len(cow) == 1 and cow[0] | {"success": float(cow[0]["success"])} == {
        "table": "table3", "domain": "hunting", "task": "hunting", "method": "copl", "reward": "focal",
        "grounding": "pretrained", "seed": "1", "instruction": "hunt a cow", "split": "seen", "episodes": "100",
        "success": 0.7, "precision": "0.9", "env_steps": str(STEPS), "hours": "0.75"}
    assert {r["task"] for r in rows if r["split"] == "unseen"} == {"hunting_unseen"}

    table = (results / "table.md").read_text()
    assert table == capsys.readouterr().out.rstrip("\n") + "\n"
    assert "| hunt a cow | 60.0 ± 10.0 (n=2) | 55.5 ± 13.6 | 10.0 ± 10.0 (n=2) | 18.8 ± 22.2 |" in table
    assert "| hunt a sheep | 20.0 ± 10.0 (n=2) | 60.0 ± 3.9 |" in table
    # per seed the mean over instructions (copl: 20 % and 40 %), then over seeds; the paper's Avg. beside
    assert "| *average* | 30.0 ± 10.0 (n=2) | 50.0 ± 8.9 | 10.0 ± 10.0 (n=2) | 16.6 ± 13.3 |" in table
    assert "| hunt a spider | 20.0 ± 10.0 (n=2) | 54.5 ± 12.7 |" in table  # zero-shot, unseen
    assert "| hunt a spider | 90.0 ± 0.0 (n=2) | 96.8 ± 1.9 |" in table  # precision, unseen
    assert "| copl-pretrained-s1 | 7,680 | 0.75 | 0.05 | done |" in table  # 2 x 90 s of evaluation

    manifest = json.loads((results / "manifest.json").read_text())
    assert manifest == {c.key: {"sha256": f"sha-{c.key}"} for c in cells.values()}
    copied = sorted(p.name for p in (results / "runs" / "lcrl_t-pretrained-s0").iterdir())
    assert copied == ["config.json", "eval_seen.csv", "eval_seen.json", "eval_seen.md", "eval_unseen.csv",
                      "eval_unseen.json", "eval_unseen.md", "metrics.csv", "policy.json", "policy.npz"]
    assert (results / "curves.png").read_bytes().startswith(b"\x89PNG")


def test_partial_cells_show_their_status_and_add_no_rows(cells, tmp_path):
    fake_run(cells["copl", 0], 2, rates(0.5, 0.1))
    fake_run(cells["copl", 1], 1)  # training: 1 of 2 updates checkpointed
    fake_run(cells["lcrl_t", 0], 2)  # trained, not evaluated; lcrl_t seed 1 not started
    results = tmp_path / "results"
    for _ in range(2):  # rebuilding from the same runs gives the same results
        mt.write_results(list(cells.values()), results, "hunting", "cmd")
        with open(results / "results.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        assert {(r["method"], r["seed"]) for r in rows} == {("copl", "0")} and len(rows) == 8
        table = (results / "table.md").read_text()
        assert "| hunt a cow | 50.0 (n=1) | 55.5 ± 13.6 |" in table and "LCRL[t]" not in table
        assert "| copl-pretrained-s1 | 3,840 | 0.50 | 0.00 | training (50%) |" in table
        assert "| lcrl_t-pretrained-s0 | 7,680 | 0.75 | 0.00 | trained, evaluation pending |" in table
        assert "| lcrl_t-pretrained-s1 | 0 | - | - | not started |" in table
        assert json.loads((results / "manifest.json").read_text()) == {"copl-pretrained-s0": {"sha256":
                                                                                              "sha-copl-pretrained-s0"}}
        assert sorted(p.name for p in (results / "runs").iterdir()) == ["copl-pretrained-s0"]


def test_dry_run_prints_the_command_and_starts_nothing(tmp_path, capsys):
    runs, results = tmp_path / "runs", tmp_path / "results"
    mt.main(["domain=hunting", "dry_run=true", f"runs_dir={runs}", f"results_dir={results}", "methods=copl",
             "seeds=1", f"total_steps={STEPS}"])
    out = capsys.readouterr().out
    assert out.splitlines() == [f"[train] copl-pretrained-s0: -m copl_jax.train env=hunting method=copl "
                                f"reward=focal grounding=pretrained seed=0 total_steps={STEPS} "
                                f"out_dir={runs / 'copl-pretrained-s0'} progress=false"]
    assert not runs.exists() and not results.exists()


def test_a_kept_run_stands_for_its_cell_on_a_fresh_machine(tmp_path, capsys):
    """The results folder's copy of a finished run is neither retrained nor re-evaluated when its run directory is
    gone, and its rows stay in the rebuilt table; a kept run of another budget does not count."""
    runs, results = tmp_path / "runs", tmp_path / "results"
    first = {m: mt.Cell(m, 0, "hunting", runs, STEPS, results) for m in ("copl", "lcrl_t")}
    fake_run(first["copl"], 2, rates(0.5, 0.1))
    mt.write_results(list(first.values()), results, "hunting", "cmd")
    table = (results / "table.md").read_text()
    capsys.readouterr()
    shutil.rmtree(runs)  # a fresh machine: the results folder came with the checkout, the runs did not

    args = ["domain=hunting", f"runs_dir={runs}", f"results_dir={results}", "methods=copl,lcrl_t", "seeds=1",
            f"total_steps={STEPS}"]
    mt.main(args + ["dry_run=true"])
    assert capsys.readouterr().out.splitlines() == [
        f"[done] copl-pretrained-s0: trained and evaluated, kept in {results / 'runs' / 'copl-pretrained-s0'}",
        f"[train] lcrl_t-pretrained-s0: -m copl_jax.train env=hunting method=lcrl_t reward=focal "
        f"grounding=pretrained seed=0 total_steps={STEPS} out_dir={runs / 'lcrl_t-pretrained-s0'} progress=false"]
    mt.main(args + ["stage=table"])
    rebuilt = (results / "table.md").read_text()
    assert rebuilt.replace(f"`python experiments/multitask.py {' '.join(args)}`", "`cmd`") == table
    assert "| copl-pretrained-s0 | 7,680 | 0.75 | 0.05 | done |" in table
    assert "| hunt a cow | 50.0 (n=1) | 55.5 ± 13.6 |" in table
    assert json.loads((results / "manifest.json").read_text()) == {"copl-pretrained-s0": {"sha256":
                                                                                          "sha-copl-pretrained-s0"}}
    longer = mt.Cell("copl", 0, "hunting", runs, 2 * STEPS, results)
    assert not longer.archived() and not longer.finished()
