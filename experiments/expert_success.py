"""Success rate of the privileged expert and of a uniform random policy on every instruction of every task.

    python experiments/expert_success.py [episodes=200] [tasks=hunt_cow,hunting,...] [seed=1234]
    python experiments/expert_success.py --help

Each instruction runs ``episodes`` episodes in parallel (one per env, first episode only), on terrain pools seeded
apart from the default. Writes experiments/results/expert_success.{csv,md}.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from copl_jax import cli
from copl_jax.world import TASKS, expert, make, single_instruction

RESULTS = Path(__file__).resolve().parent / "results"
COMMAND = cli.Command(
    "python experiments/expert_success.py", __doc__.splitlines()[0],
    cli.Key("episodes", cli.Int(ge=1), 200, "episodes per instruction and policy"),
    cli.Key("tasks", cli.List(cli.Choice(*TASKS), nonempty=True), tuple(TASKS), "task sets, comma-separated"),
    cli.Key("seed", cli.Int(ge=0), 1234, "terrain pool seed (the default pool uses 0)"),
    cli.Key("progress", cli.Bool(), True, "a progress bar over the instructions"),
    examples=("python experiments/expert_success.py episodes=50 tasks=hunt_cow,milk_cow",),
)


def success_rate(env, params, policy, episodes: int, seed: int) -> tuple[float, float, float]:
    """(success rate, failure rate, mean length of successful episodes) over ``episodes`` first episodes."""
    steps = int(params.tasks.max_steps.max())

    def run(key):
        _, state = env.reset(key, params)

        def body(carry, k):
            state, done, success, failure, length = carry
            k_act, k_step = jax.random.split(k)
            action = policy(k_act, state, params)
            _, state, _, terminated, truncated, info = env.step(k_step, state, action, params)
            ends = ~done & (terminated | truncated)
            success = success | (ends & info["success"])
            failure = failure | (ends & info["failure"])
            length = jnp.where(ends, info["episode_step"], length)
            return (state, done | terminated | truncated, success, failure, length), None

        init = (state, jnp.bool_(False), jnp.bool_(False), jnp.bool_(False), jnp.int32(0))
        (_, _, success, failure, length), _ = jax.lax.scan(body, init, jax.random.split(key, steps))
        return success, failure, length

    keys = jax.random.split(jax.random.PRNGKey(seed), episodes)
    success, failure, length = jax.jit(jax.vmap(run))(keys)
    success, failure, length = map(np.asarray, (success, failure, length))
    mean_len = float(length[success].mean()) if success.any() else float("nan")
    return float(success.mean()), float(failure.mean()), mean_len


def main(argv: list[str] | None = None):
    from tqdm import tqdm

    args = COMMAND.parse(argv)
    rows = []
    bar = tqdm(total=sum(len(TASKS[name]) for name in args.tasks), desc="instructions", disable=not args.progress)
    for name in args.tasks:
        env, params = make(name, seed=args.seed)
        for i, ins in enumerate(env.instructions):
            p = single_instruction(params, i)
            t0 = time.time()
            e = success_rate(env, p, expert.act, args.episodes, seed=i)
            r = success_rate(env, p, expert.random_act, args.episodes, seed=100 + i)
            rows.append({"task": name, "instruction": ins.text, "expert_success": e[0], "expert_failure": e[1],
                         "expert_mean_steps": e[2], "random_success": r[0], "random_failure": r[1],
                         "max_steps": ins.max_steps})
            tqdm.write(f"{name:16s} {ins.text:22s} expert {e[0]:6.1%} (fail {e[1]:5.1%}, {e[2]:5.1f} steps)  "
                       f"random {r[0]:6.1%} (fail {r[1]:5.1%})  [{time.time() - t0:.0f} s]")
            bar.update(1)
    bar.close()
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "expert_success.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    lines = [f"Expert and uniform random policy, {args.episodes} episodes per instruction "
             f"(`python experiments/expert_success.py episodes={args.episodes}`).", "",
             "| task | instruction | expert success | expert failure | expert steps (mean, successes) | "
             "random success | random failure | max steps |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['task']} | {r['instruction']} | {r['expert_success']:.1%} | {r['expert_failure']:.1%} | "
                     f"{r['expert_mean_steps']:.1f} | {r['random_success']:.1%} | {r['random_failure']:.1%} | "
                     f"{r['max_steps']} |")
    (RESULTS / "expert_success.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
