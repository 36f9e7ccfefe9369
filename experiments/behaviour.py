"""What Table 1's trained agents do: how often the target is in sight, how near they get, what each reward pays.

    python experiments/behaviour.py                          # every finished Table 1 run, 4,000 steps each
    python experiments/behaviour.py rewards=focal,mineclip steps=2000

Each finished run of Table 1 (``runs/TASK-single-REWARD-sSEED``) plays its task for ``steps`` steps in ``envs`` envs
on a terrain pool no run trained on. Along its trajectory: the share of steps with the target in sight, the median
distance to it while in sight, the share of steps within the mob reach (``reach_mob``, 3 blocks), and the focal
reward (denoised map, Gaussian kernel, before its coefficient) and MineCLIP's reward per step, both computed as the
trainer computes them whichever reward the agent trained on. A reward that pays for the target seen from afar
shows as a high per-step figure at a large distance. Output: ``experiments/results/single_task/behaviour.{csv,md}``.

An agent already in that CSV with the same policy file and grounding weights (their sha256), envs, world seed and
steps is not played again: its row is kept, so rerunning after a new cell costs only the new agents. The CSV holds the
agents of the last call only (a call with ``tasks=`` or ``rewards=`` writes just those); delete it to play every agent
afresh, as after a change to how this script measures.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from copl_jax import cli, experiment
from copl_jax.grounding import read_manifest
from copl_jax.grounding.pretrained import ASSETS
from copl_jax.policy import load_agent, sha256
from copl_jax.world.env import WorldConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the scripts folder is not a package
from correlation import PLAY_KEYS, TASKS_KEY, policies, trained_rows

REWARDS = ("focal", "mineclip", "ndclip", "sparse")
REACH = WorldConfig.reach_mob  # how near a mob must be to be hit
METRICS = ["in_view", "distance_in_view", "in_reach", "focal_per_step", "mineclip_per_step"]
# how the row was made: a row is reused only if these match the call's
PROVENANCE = ["policy_sha256", "grounding_sha256", "envs", "world_seed"]
COLUMNS = ["task", "reward", "seed", "steps", *METRICS, "episodes_ended", *PROVENANCE]
COMMAND = cli.Command(
    "python experiments/behaviour.py", __doc__.splitlines()[0], TASKS_KEY,
    cli.Key("rewards", cli.List(cli.Choice(*REWARDS), nonempty=True), REWARDS, "the rewards the agents trained on"),
    cli.Key("steps", cli.Int(ge=100), 4_000, "steps per agent"),
    *PLAY_KEYS,
    cli.Key("results_dir", cli.Path(), "experiments/results/single_task",
            "where Table 1's runs are archived (runs/TASK-single-REWARD-sSEED/policy.npz) and the output goes"),
)


def agents(results_dir: Path, tasks, rewards) -> list[tuple[str, str, int, Path]]:
    """(task, reward, seed, policy) of every archived Table 1 run, in table order."""
    return [(task, reward, int(p.parent.name.rsplit("-s", 1)[1]), p)
            for task in tasks for reward in rewards for p in policies(task, results_dir, None, reward)]


def summarise(d: dict[str, np.ndarray]) -> dict:
    keep = ~d["done"]  # an episode's last frame is the final one, not the next state's
    dist, seen = d["distance"][keep], d["in_view"][keep]
    return {"steps": int(keep.sum()), "in_view": float(seen.mean()),
            "distance_in_view": float(np.median(dist[seen])) if seen.any() else float("nan"),
            "in_reach": float((dist <= REACH).mean()), "focal_per_step": float(d["focal"][keep].mean()),
            "mineclip_per_step": float(d["mineclip"][keep].mean()), "episodes_ended": int(d["done"].sum())}


def markdown(rows: list[dict], command: str) -> str:
    lines = ["# What Table 1's trained agents do", "",
             (f"Command: `{command}`. Each trained agent on its task, on a terrain pool no run trained on, mean over "
             "seeds (n): the share of steps with the target in sight, the median distance to it while in sight "
             f"(blocks), the share of steps within the mob reach ({REACH:g} blocks), the focal reward per step (before "
             "its coefficient) and MineCLIP's reward per step along the agent's own trajectory, and episodes ended "
             "(a hunt ends at a kill of the target or the 200-step limit) per 1,000 steps."), "",
             ("| task | trained on | n | target in sight | distance in sight | in reach | focal / step | MineCLIP / step "
             "| episodes / 1k steps |"), "|---" * 9 + "|"]
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["task"], r["reward"]), []).append(r)
    for (task, reward), rs in groups.items():
        mean = {k: np.mean([r[k] for r in rs]) for k in METRICS}
        per_k = 1000 * sum(r["episodes_ended"] for r in rs) / sum(r["steps"] + r["episodes_ended"] for r in rs)
        lines.append(f"| {task} | {reward} | {len(rs)} | {100 * mean['in_view']:.0f}% | "
                     f"{mean['distance_in_view']:.1f} | {100 * mean['in_reach']:.0f}% | {mean['focal_per_step']:.3f} | "
                     f"{mean['mineclip_per_step']:.3f} | {per_k:.1f} |")
    return "\n".join(lines) + "\n"


def grounding_sha256(policy: Path) -> str:
    """The sha256 of the grounding weights the agent of ``policy`` is played with (its config's, else the shipped)."""
    cfg = load_agent(policy)[0]
    return read_manifest(cfg.grounding_path or ASSETS)["sha256"]


def reusable(old: list[dict], task: str, reward: str, seed: int, shas: tuple[str, str], envs: int, world_seed: int,
             steps: int) -> dict | None:
    """The row of ``old`` (read back from the CSV) made by this very policy file and grounding weights (``shas``),
    played as asked, as numbers; or None. Every played step is counted once, kept or ending an episode, so the two add
    up to the steps asked."""
    for r in old:
        if (r.get("task"), r.get("reward"), r.get("seed"), r.get("policy_sha256"), r.get("grounding_sha256"),
                r.get("envs"), r.get("world_seed")) == (task, reward, str(seed), *shas, str(envs), str(world_seed)) \
                and int(r["steps"]) + int(r["episodes_ended"]) == steps:
            return {"task": task, "reward": reward, "seed": seed, "steps": int(r["steps"]),
                    **{k: float(r[k]) for k in METRICS}, "episodes_ended": int(r["episodes_ended"]),
                    "policy_sha256": shas[0], "grounding_sha256": shas[1], "envs": envs, "world_seed": world_seed}
    return None


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    args = COMMAND.parse(argv)
    results_dir = experiment.in_repo(args.results_dir)
    found = agents(results_dir, args.tasks, args.rewards)
    if not found:
        COMMAND.refuse(f"no finished Table 1 run under {results_dir / 'runs'} for tasks={','.join(args.tasks)} and "
                       f"rewards={','.join(args.rewards)}; run `python experiments/single_task.py table=1` first")
    stem = results_dir / "behaviour"
    old = experiment.read_csv(stem.with_suffix(".csv")) if stem.with_suffix(".csv").exists() else []
    per_env = max(args.steps // args.envs, 1)
    rows = []
    with cli.user_errors():
        for task, reward, seed, policy in found:
            shas = (sha256(policy), grounding_sha256(policy))
            row = reusable(old, task, reward, seed, shas, args.envs, args.world_seed, per_env * args.envs)
            kept = row is not None
            if not kept:
                data = trained_rows(policy, per_env, args.envs, args.world_seed)
                row = {"task": task, "reward": reward, "seed": seed, **summarise(data), "policy_sha256": shas[0],
                       "grounding_sha256": shas[1], "envs": args.envs, "world_seed": args.world_seed}
            rows.append(row)
            print(f"{task} {reward} s{seed}{' (kept from the CSV)' if kept else ''}: "
                  + ", ".join(f"{k} {row[k]:.3g}" for k in METRICS), flush=True)
        command = " ".join(["python experiments/behaviour.py", *argv])
        report = experiment.write_report(stem, rows, COLUMNS, markdown(rows, command))
    print(report.read_text())


if __name__ == "__main__":
    main()
