"""Renderer throughput: frames/s of ``render`` for 64 vmapped environments at the default resolution and about 2x
and 4x the pixels, next to Craftax-Classic-Pixels (random policy, 64 envs) in the same interleaved run; and how many
pixels tall a chicken is at 7 and 10 blocks at each resolution.

    python -m benchmarks.bench_render [envs=64] [frames=8] [repeats=5] [task=hunting]
    python -m benchmarks.bench_render --help     # every key

Each timed call renders ``frames=`` batches inside one jitted scan (the view turns between them, outputs are summed
so nothing is optimised away). States come from a short random-policy rollout, so views and animals vary.
Writes benchmarks/results/render.{json,md}. Besides wall-clock frames/s it reports frames per CPU-second times the
number of cores: on a machine shared with other jobs that is the steadier estimate of the idle-machine rate.
"""

from __future__ import annotations

import os
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks.common import machine, uniform_multidiscrete, write_results
from copl_jax import cli
from copl_jax.world import ACTION_DIMS, make
from copl_jax.world.blocks import BLOCK
from copl_jax.world.classes import CLASS
from copl_jax.world.mob_types import MOB
from copl_jax.world.render import render
from copl_jax.world.state import EnvParams

DEFAULT_HW = (EnvParams.__dataclass_fields__["image_height"].default,
              EnvParams.__dataclass_fields__["image_width"].default)


def resolutions() -> dict[str, tuple[int, int]]:
    h, w = DEFAULT_HW
    return {"1x": (h, w), "2x": (round(h * 2**0.5 / 2) * 2, round(w * 2**0.5 / 2) * 2), "4x": (2 * h, 2 * w)}


def rollout_states(task: str, num_envs: int, steps: int, seed: int = 0):
    """States of ``num_envs`` envs after ``steps`` random-policy steps (varied positions, views and animals)."""
    env, params = make(task)
    sample = uniform_multidiscrete(ACTION_DIMS)

    @jax.jit
    def run(key):
        _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, num_envs), params)

        def body(state, k):
            k_act, k_step = jax.random.split(k)
            _, state, *_ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(k_step, num_envs), state, sample(jax.random.split(k_act, num_envs)), params)
            return state, None

        return jax.lax.scan(body, state, jax.random.split(key, steps))[0]

    return run(jax.random.PRNGKey(seed)), params


def render_scan(params, frames: int):
    """jitted (states) -> checksum: ``frames`` batched renders, turning the view 7 degrees between them."""

    @jax.jit
    def run(states):
        def body(total, i):
            agent = states.agent.replace(yaw=states.agent.yaw + 7.0 * i)
            rgb, seg = jax.vmap(render, in_axes=(0, None))(states.replace(agent=agent), params)
            return total + jnp.sum(rgb, dtype=jnp.int32) + jnp.sum(seg), None

        return jax.lax.scan(body, jnp.int32(0), jnp.arange(frames, dtype=jnp.float32))[0]

    return run


def craftax_scan(num_envs: int, steps: int):
    """jitted (key) -> checksum: ``steps`` auto-resetting random-policy steps of Craftax-Classic-Pixels."""
    from craftax.craftax_env import make_craftax_env_from_name

    env = make_craftax_env_from_name("Craftax-Classic-Pixels-v1", auto_reset=True)
    params = env.default_params
    n = env.action_space(params).n

    @jax.jit
    def run(key):
        _, state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(key, num_envs), params)

        def body(carry, k):
            state, total = carry
            k_act, k_step = jax.random.split(k)
            actions = jax.random.randint(k_act, (num_envs,), 0, n)
            obs, state, *_ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(k_step, num_envs), state, actions, params)
            return (state, total + jnp.sum(obs)), None

        return jax.lax.scan(body, (state, jnp.float32(0)), jax.random.split(key, steps))[0][1]

    return run


def timed(fns: dict, frames: dict, repeats: int) -> dict:
    """Compile each function, then time them in turn ``repeats`` times (A B A B ...)."""
    out = {}
    for label, (fn, arg) in fns.items():
        t0 = time.perf_counter()
        jax.block_until_ready(fn(arg()))
        out[label] = {"first_call_s": time.perf_counter() - t0, "wall_fps": [], "cpu_fps": []}
    cores = os.cpu_count() or 1
    for _ in range(repeats):
        for label, (fn, arg) in fns.items():
            a = arg()
            jax.block_until_ready(a)
            t0, c0 = time.perf_counter(), time.process_time()
            jax.block_until_ready(fn(a))
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            out[label]["wall_fps"].append(frames[label] / wall)
            out[label]["cpu_fps"].append(frames[label] * cores / cpu)
    for r in out.values():
        r["median_wall_fps"] = statistics.median(r["wall_fps"])
        r["median_cpu_fps"] = statistics.median(r["cpu_fps"])
    return out


def chicken_scene(state, distance: float, ground: int = 4):
    """``state`` (one env's) turned into flat grass (bedrock, stone, dirt, grass at y = ground - 1) with the agent
    at (24.5, ground, 10.5) looking along +z with the eyes level, and one chicken ``distance`` blocks ahead: every
    other animal and drop gone. Only the fields the renderer reads are set."""
    blocks = np.zeros(state.blocks.shape, np.uint8)
    blocks[:, 0] = BLOCK["bedrock"]
    blocks[:, 1 : ground - 2] = BLOCK["stone"]
    blocks[:, ground - 2 : ground - 1] = BLOCK["dirt"]
    blocks[:, ground - 1] = BLOCK["grass"]
    n = state.mobs.kind.shape[0]
    first = np.arange(n) == 0
    mobs = state.mobs.replace(
        kind=jnp.asarray(np.where(first, MOB["chicken"], -1), jnp.int32),
        pos=jnp.asarray(np.where(first[:, None], [24.5, ground, 10.5 + distance], 0.0), jnp.float32),
        heading=jnp.asarray(np.where(first, 90.0, 0.0), jnp.float32),
        alive=jnp.asarray(first), sheared=jnp.zeros(n, bool))
    agent = state.agent.replace(pos=jnp.asarray([24.5, ground, 10.5], jnp.float32), yaw=jnp.float32(0.0),
                                pitch=jnp.float32(0.0))
    drops = state.drops.replace(alive=jnp.zeros_like(state.drops.alive))
    return state.replace(blocks=jnp.asarray(blocks), agent=agent, mobs=mobs, drops=drops)


def chicken_heights(state, params, resolutions_: dict, distances=(7.0, 10.0)) -> dict:
    """Rows covered by a chicken (height 0.7) standing ``distance`` blocks ahead on flat grass, eyes level, in a
    scene made from one env's ``state``."""
    out = {}
    for label, (h, w) in resolutions_.items():
        params_hw = params.replace(image_height=h, image_width=w)
        f = jax.jit(render)
        for d in distances:
            seg = np.asarray(f(chicken_scene(state, d), params_hw)[1])
            rows = np.nonzero((seg == CLASS["chicken"]).any(axis=1))[0]
            focal = (h / 2) / np.tan(np.radians(params_hw.vertical_fov / 2))
            out[f"{h}x{w} @ {d:g}"] = {"rows": int(rows.size), "pinhole_estimate": round(float(0.7 * focal / d), 2)}
    return out


COMMAND = cli.Command(
    "python -m benchmarks.bench_render", __doc__.split("\n\n")[0],
    cli.Key("envs", cli.Int(ge=1), 64, "vmapped environments (and Craftax envs)"),
    cli.Key("frames", cli.Int(ge=1), 8, "batched renders per timed call"),
    cli.Key("repeats", cli.Int(ge=1), 5, "interleaved timed runs (the median is reported)"),
    cli.Key("task", cli.Str(nonempty=True), "hunting", "the task set whose rollout gives the rendered states"),
    cli.Key("craftax_steps", cli.Int(ge=1), 50, "Craftax-Classic-Pixels env steps per timed call"),
    cli.Key("craftax", cli.Bool(), True, "false: no Craftax-Classic-Pixels row"),
    examples=("python -m benchmarks.bench_render envs=64 frames=8 repeats=3",
              "python -m benchmarks.bench_render envs=4 frames=1 repeats=1 craftax=false"),
)


def main(argv=None):
    args = COMMAND.parse(argv)

    states, params = rollout_states(args.task, args.envs, steps=30)
    fns, frames = {}, {}
    for label, (h, w) in resolutions().items():
        name = f"render {h}x{w} ({label} pixels)"
        fns[name] = (render_scan(params.replace(image_height=h, image_width=w), args.frames), lambda: states)
        frames[name] = args.envs * args.frames
    if args.craftax:
        keys = iter(jax.random.split(jax.random.PRNGKey(1), 10 * args.repeats + 10))
        fns["Craftax-Classic-Pixels env steps (random policy)"] = (craftax_scan(args.envs, args.craftax_steps),
                                                                    lambda: next(keys))
        frames["Craftax-Classic-Pixels env steps (random policy)"] = args.envs * args.craftax_steps
    rows = timed(fns, frames, args.repeats)
    heights = chicken_heights(jax.tree.map(lambda x: x[0], states), params, resolutions())

    lines = [
        f"Renderer throughput: {args.envs} envs vmapped, jitted, {args.frames} batched frames per timed call, states "
        f"from a 30-step random rollout of task {args.task}; median of {args.repeats} interleaved runs.", "",
        f"Machine: {machine()}. Command: `python -m benchmarks.bench_render envs={args.envs} frames={args.frames} "
        f"repeats={args.repeats}`", "",
        "| what | frames/s (wall, median) | frames/s (CPU-time x cores, median) | wall runs | first call s |",
        "|---|---|---|---|---|"]
    for label, r in rows.items():
        runs = ", ".join(f"{x:,.0f}" for x in r["wall_fps"])
        lines.append(f"| {label} | {r['median_wall_fps']:,.0f} | {r['median_cpu_fps']:,.0f} | {runs} | "
                     f"{r['first_call_s']:.1f} |")
    lines += ["", "Chicken (0.7 blocks tall) standing on flat grass straight ahead, eyes level: image rows it covers.",
              "", "| resolution @ distance | rows | pinhole estimate 0.7 f / d |", "|---|---|---|"]
    for label, r in heights.items():
        lines.append(f"| {label} | {r['rows']} | {r['pinhole_estimate']} |")
    md = "\n".join(lines) + "\n"
    print(md)
    write_results("render", {"machine": machine(), "args": dict(args), "results": rows, "chicken_rows": heights}, md)


if __name__ == "__main__":
    main()
