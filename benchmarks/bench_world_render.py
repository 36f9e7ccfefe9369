"""Env + render throughput: the world stepping with first-person RGB in every observation, at the default
resolution and at about 2x and 4x the pixels, next to Craftax-Classic-Pixels (random policy) in the same run.

    python benchmarks/bench_world_render.py [--envs 64] [--steps 200] [--repeats 3]

Observations are consumed (summed) so no rendering is optimised away; Craftax's pixels are consumed the same way.
Writes benchmarks/results/world_render.{json,md}.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402

from common import interleaved_rates, machine, random_rollout, uniform_multidiscrete, write_results  # noqa: E402
from copl_jax.world import ACTION_DIMS, make  # noqa: E402
from copl_jax.world.state import EnvParams  # noqa: E402

DEFAULT_HW = (EnvParams.__dataclass_fields__["image_height"].default, EnvParams.__dataclass_fields__["image_width"].default)


def resolutions() -> dict[str, tuple[int, int]]:
    h, w = DEFAULT_HW
    return {"1x": (h, w), "2x": (round(h * 2 ** 0.5 / 2) * 2, round(w * 2 ** 0.5 / 2) * 2), "4x": (2 * h, 2 * w)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--task", default="hunting")
    args = parser.parse_args()

    fns = {}
    for label, (h, w) in resolutions().items():
        env, params = make(args.task, render=True, image_height=h, image_width=w)
        fns[f"copl_jax world + render {h}x{w} ({label} pixels)"] = random_rollout(
            env, params, args.envs, args.steps, uniform_multidiscrete(ACTION_DIMS), consume_obs=True)
    from craftax.craftax_env import make_craftax_env_from_name

    cenv = make_craftax_env_from_name("Craftax-Classic-Pixels-v1", auto_reset=True)
    cparams = cenv.default_params
    n = cenv.action_space(cparams).n
    fns["Craftax-Classic-Pixels"] = random_rollout(
        cenv, cparams, args.envs, args.steps, lambda keys: jax.vmap(lambda k: jax.random.randint(k, (), 0, n))(keys),
        consume_obs=True)
    rows = interleaved_rates(fns, args.envs, args.steps, args.repeats)
    base = rows["Craftax-Classic-Pixels"]["steps_per_s"]
    lines = [
        f"Env + render throughput ({args.envs} envs, random policy, auto-reset, task {args.task}, observations "
        "consumed).", "",
        f"Machine: {machine()}. Command: `python benchmarks/bench_world_render.py --envs {args.envs} --steps "
        f"{args.steps} --repeats {args.repeats}`", "",
        "| env | steps/s = frames/s (median) | x Craftax-Classic-Pixels | runs | first call s |", "|---|---|---|---|---|"]
    for label, r in rows.items():
        runs = ", ".join(f"{x:,.0f}" for x in r["runs"])
        lines.append(f"| {label} | {r['steps_per_s']:,.0f} | {r['steps_per_s'] / base:.2f} | {runs} | "
                     f"{r['first_call_s']:.1f} |")
    lines += ["", "Goal: >= 1.5x Craftax-Classic-Pixels at the default resolution.", ""]
    md = "\n".join(lines)
    print(md)
    write_results("world_render", {"machine": machine(), "args": vars(args), "results": rows}, md)


if __name__ == "__main__":
    main()
