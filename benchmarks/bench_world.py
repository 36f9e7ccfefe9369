"""Env-only throughput: copl_jax's world (no rendering, auto-reset, random policy) next to Craftax-Classic-Symbolic.

    python benchmarks/bench_world.py [--envs 64] [--steps 500] [--repeats 5]

Both run as one jitted ``lax.scan`` over vmapped steps in the same process, interleaved, so the ratio holds on a
noisy machine. Writes benchmarks/results/world.{json,md}.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402

from common import interleaved_rates, machine, random_rollout, uniform_multidiscrete, write_results  # noqa: E402
from copl_jax.world import ACTION_DIMS, make  # noqa: E402


def craftax_rollout(num_envs, num_steps, name="Craftax-Classic-Symbolic-v1"):
    from craftax.craftax_env import make_craftax_env_from_name

    env = make_craftax_env_from_name(name, auto_reset=True)
    params = env.default_params
    n_actions = env.action_space(params).n

    def sampler(keys):
        return jax.vmap(lambda k: jax.random.randint(k, (), 0, n_actions))(keys)

    return random_rollout(env, params, num_envs, num_steps, sampler)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--tasks", default="hunting,harvest", help="copl_jax task sets, comma-separated")
    args = parser.parse_args()

    fns = {}
    for task in args.tasks.split(","):
        env, params = make(task)
        fns[f"copl_jax world, {task}"] = random_rollout(env, params, args.envs, args.steps,
                                                        uniform_multidiscrete(ACTION_DIMS))
    fns["Craftax-Classic-Symbolic"] = craftax_rollout(args.envs, args.steps)
    rows = interleaved_rates(fns, args.envs, args.steps, args.repeats)
    base = rows["Craftax-Classic-Symbolic"]["steps_per_s"]
    ratios = {label: r["steps_per_s"] / base for label, r in rows.items() if label.startswith("copl_jax")}
    lines = [
        f"# Env-only throughput ({args.envs} envs, random policy, auto-reset, no rendering)",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/bench_world.py --envs {args.envs} --steps {args.steps} "
        f"--repeats {args.repeats} --tasks {args.tasks}`",
        "",
        "| env | steps/s (median) | runs | first call (compile) s |",
        "|---|---|---|---|",
    ]
    for label, r in rows.items():
        runs = ", ".join(f"{x:,.0f}" for x in r["runs"])
        lines.append(f"| {label} | {r['steps_per_s']:,.0f} | {runs} | {r['first_call_s']:.1f} |")
    lines.append("")
    lines += [f"Ratio {label} / Craftax-Classic-Symbolic: **{ratio:.1f}x** (goal >= 10x)" for label, ratio in
              ratios.items()]
    md = "\n".join(lines) + "\n"
    print(md)
    write_results("world", {"machine": machine(), "args": vars(args), "results": rows, "ratios": ratios}, md)


if __name__ == "__main__":
    main()
