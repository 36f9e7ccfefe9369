"""The paper's correlation table: how the focal and MineCLIP rewards track the distance to the target.

    python experiments/correlation.py                        # Table 1's focal agents, 10,000 steps per task
    python experiments/correlation.py tasks=hunt_cow steps=2000

The paper's protocol: the trained Focal agents of Table 1 play each hunting task for ``steps`` steps (split over the
seeds found, each in ``envs`` envs on a terrain pool no run trained on); along those trajectories the focal reward
(denoised map, Gaussian kernel) and MineCLIP's reward (the last 16 frames against the task prompt and 31 negatives)
are computed exactly as the trainer computes them, and each is ranked against the ground-truth distance to the
nearest target, the distance set to infinity while no target is in sight; Spearman's rank correlation. Beside them,
the same on the privileged expert's episodes (``source=expert``), and both restricted to the steps with the target
in sight (``spearman_in_view``). An episode's last step is left out (its frame is the final one, not the next
state's). Output: ``experiments/results/single_task/correlation.{csv,md}``; csv columns ``reward, task, spearman,
steps, source, spearman_in_view``.
"""

from __future__ import annotations

import sys
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from copl_jax import cli, experiment
from copl_jax.experiment import portable

HUNTS = ("hunt_cow", "hunt_sheep", "hunt_pig", "hunt_chicken")
PAPER = {"focal": {"hunt_cow": -0.704, "hunt_sheep": -0.701, "hunt_pig": -0.761, "hunt_chicken": -0.835},
         "mineclip": {"hunt_cow": -0.374, "hunt_sheep": -0.585, "hunt_pig": -0.460, "hunt_chicken": -0.544}}
COLUMNS = ["reward", "task", "spearman", "steps", "source", "spearman_in_view"]
TASKS_KEY = cli.Key("tasks", cli.List(cli.Choice(*HUNTS), nonempty=True), HUNTS, "the hunting tasks")
# how the trained agents are played (experiments/behaviour.py plays them the same way)
PLAY_KEYS = (cli.Key("envs", cli.Int(ge=1), 20, "envs run at once"),
             cli.Key("world_seed", cli.Int(ge=0), 4321, "the terrain pool (training uses 0)"))
COMMAND = cli.Command(
    "python experiments/correlation.py", __doc__.splitlines()[0], TASKS_KEY,
    cli.Key("steps", cli.Int(ge=100), 10_000, "steps per task (split over the trained seeds; the expert's too)"),
    *PLAY_KEYS,
    cli.Key("results_dir", cli.Path(), "experiments/results/single_task",
            "where Table 1's runs are kept (runs/TASK-single-focal-sSEED/policy.npz) and the output goes"),
    cli.Key("runs_dir", cli.Optional(cli.Path()), None,
            "also look for unarchived runs here; null: ~/copl_runs/single"),
)


def policies(task: str, results_dir: Path, runs_dir: Path | None, reward: str = "focal") -> list[Path]:
    """Table 1's ``reward`` policies of ``task``, one per seed: the archived copy, else the run directory's export
    (``runs_dir`` None: the archive only)."""
    found = {}
    for home in (runs_dir, results_dir / "runs"):
        for d in sorted(home.glob(f"{task}-single-{reward}-s*")) if home and home.is_dir() else ():
            if (d / "policy.npz").exists() and d.name.rsplit("-s", 1)[1].isdigit():
                found[d.name] = d / "policy.npz"  # the archive wins: it comes second
    return list(found.values())


@partial(jax.jit, static_argnames=("stepper", "envs", "steps"))
def _trajectory(stepper, params, key, envs, steps):
    from copl_jax import rewards
    from copl_jax.world.targets import nearest_target

    g, clip_reward = stepper.g, rewards.MineClip(1.0)
    k_reset, k_run = jax.random.split(key)
    carry = stepper.reset(k_reset, envs, stagger=False)
    window = clip_reward.window_start(carry.inputs.image_emb, g)

    def body(state, k):
        carry, window = state
        carry, _, stats, seen, _ = stepper.step(params, carry, k, None)
        focal = rewards.focal_reward(seen.reward_map, g.kernel)
        mineclip, window = clip_reward.advance(window, seen.image_emb, carry.inputs.image_emb, stats.done,
                                               stats.task_id, g)
        # where no episode ended the next state is the one the scored frame shows
        target = jax.vmap(nearest_target, in_axes=(0, None))(carry.env_state, stepper.params)
        return (carry, window), (focal, mineclip, target.distance, target.in_view, stats.done)

    _, out = jax.lax.scan(body, (carry, window), jax.random.split(k_run, steps))
    return out


def trained_rows(policy: Path, steps: int, envs: int, world_seed: int) -> dict[str, np.ndarray]:
    """The agent of ``policy`` for ``steps`` steps per env: focal, MineCLIP, distance, in view, done [T, E]."""
    from copl_jax.evaluate import evaluation_program
    from copl_jax.policy import load_agent

    cfg, params, _ = load_agent(policy)
    trainer, _ = evaluation_program(cfg, cfg.env, envs, world_seed=world_seed, envs=envs)
    stepper = trainer.make_stepper(trainer.env_params, trainer.grounder)
    seed_params = jax.tree.map(lambda x: jnp.asarray(np.asarray(x[0])), params)
    out = _trajectory(stepper, seed_params, jax.random.PRNGKey(world_seed), envs, steps)
    return dict(zip(("focal", "mineclip", "distance", "in_view", "done"), (np.asarray(x) for x in out)))


def expert_rows(task: str, steps: int, envs: int, world_seed: int) -> dict[str, np.ndarray]:
    from copl_jax.reward_study import policy_episodes, score_frames, task_grounder

    params, g = task_grounder(task)
    rgb, distance, in_view, first, _, done = (np.asarray(x) for x in policy_episodes(
        task, "expert", envs, steps, world_seed, params.image.config.image_hw))
    focal, mineclip, _ = score_frames(g, rgb, first)
    return {"focal": focal, "mineclip": mineclip, "distance": distance, "in_view": in_view, "done": done}


def correlate(data: list[dict[str, np.ndarray]], task: str, source: str) -> list[dict]:
    from copl_jax.reward_study import spearman_with_distance

    keep = [~d["done"] for d in data]
    cat = {k: np.concatenate([d[k][m] for d, m in zip(data, keep)]) for k in ("focal", "mineclip", "distance",
                                                                            "in_view")}
    return [{"reward": name, "task": task, "source": source, "steps": int(cat[name].size),
             "spearman": spearman_with_distance(cat[name], cat["distance"], cat["in_view"], "paper"),
             "spearman_in_view": spearman_with_distance(cat[name], cat["distance"], cat["in_view"], "in_view")}
            for name in ("focal", "mineclip")]


def markdown(rows: list[dict], command: str, sources: dict[str, list[str]]) -> str:
    def cell(reward, task, source, key="spearman"):
        r = [x for x in rows if (x["reward"], x["task"], x["source"]) == (reward, task, source)]
        return "-" if not r or not np.isfinite(r[0][key]) else f"{r[0][key]:.3f}"

    tasks = list(dict.fromkeys(r["task"] for r in rows))
    lines = ["# Spearman correlation of the rewards with the distance to the target (the paper's appendix table)", "",
             f"Command: `{command}`. Along the trajectories of Table 1's trained Focal agents (`trained`) and of the "
             "privileged expert (`expert`), on a terrain pool no run trained on: Spearman's rank correlation of each "
             "reward with the ground-truth distance to the nearest target, the distance infinite while none is in "
             "sight (the paper's protocol); negative: the reward grows as the target nears. In brackets: over the "
             "steps with the target in sight only. The paper's figures (MineDojo, its trained agents) beside.", "",
             "| reward | source | " + " | ".join(tasks) + " |", "|---" * (2 + len(tasks)) + "|"]
    for reward in ("focal", "mineclip"):
        for source in ("trained", "expert"):
            if not any(r["source"] == source for r in rows):
                continue
            lines.append(f"| {'Focal' if reward == 'focal' else 'MineCLIP'} | {source} | " + " | ".join(
                f"{cell(reward, t, source)} ({cell(reward, t, source, 'spearman_in_view')})" for t in tasks) + " |")
        lines.append(f"| {'Focal' if reward == 'focal' else 'MineCLIP'} | paper | "
                     + " | ".join(f"{PAPER[reward][t]:.3f}" for t in tasks) + " |")
    lines += ["", "Steps per row (episode ends left out): " + "; ".join(
        f"{t} {next(r['steps'] for r in rows if r['task'] == t and r['source'] == s)} {s}"
        for t in tasks for s in ("trained", "expert") if any(r["task"] == t and r["source"] == s for r in rows)),
        "", "Trained agents: " + "; ".join(f"{t}: {', '.join(f'`{p}`' for p in ps) or 'none yet'}"
                                           for t, ps in sources.items())]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    args = COMMAND.parse(argv)
    results_dir = experiment.in_repo(args.results_dir)
    runs_dir = experiment.runs_home(args.runs_dir, "single")
    rows, sources = [], {}
    with cli.user_errors():
        for task in args.tasks:
            found = policies(task, results_dir, runs_dir)
            sources[task] = [portable(p) for p in found]
            if found:
                per_seed = max(args.steps // (len(found) * args.envs), 1)
                rows += correlate([trained_rows(p, per_seed, args.envs, args.world_seed) for p in found], task,
                                  "trained")
            rows += correlate([expert_rows(task, max(args.steps // args.envs, 1), args.envs, args.world_seed)],
                              task, "expert")
            print(f"{task}: " + ", ".join(f"{r['reward']} {r['source']} {r['spearman']:.3f}" for r in rows
                                          if r["task"] == task), flush=True)
        command = " ".join(["python experiments/correlation.py", *argv])
        report = experiment.write_report(results_dir / "correlation", rows, COLUMNS, markdown(rows, command, sources))
    print(report.read_text())


if __name__ == "__main__":
    main()
