"""Play the privileged expert (or a random policy) on a task and report success and speed.

    python -m copl_jax.world task=hunting episodes=64 policy=expert
    python -m copl_jax.world --help
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from copl_jax import cli
from copl_jax.world import TASKS, expert, make

POLICIES = {"expert": expert.act, "random": expert.random_act}
COMMAND = cli.Command(
    "python -m copl_jax.world", __doc__.splitlines()[0],
    cli.Key("task", cli.Choice(*sorted(TASKS)), "hunting", "the task set"),
    cli.Key("episodes", cli.Int(ge=1), 64, "episodes played side by side (one per env)"),
    cli.Key("policy", cli.Choice(*POLICIES), "expert", "the privileged expert or a uniform random policy"),
    cli.Key("seed", cli.Int(ge=0), 0, "the episodes' random key"),
    examples=("python -m copl_jax.world task=hunt_cow episodes=256 policy=random",),
)


def parse(argv: list[str] | None) -> cli.Args:
    return COMMAND.parse(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse(argv)
    env, params = make(args.task)
    policy = POLICIES[args.policy]
    episodes = args.episodes
    steps = int(params.tasks.max_steps.max())

    def run(key):
        _, state = env.reset(key, params)

        def body(carry, k):
            state, done, success = carry
            k_act, k_step = jax.random.split(k)
            _, state, _, terminated, truncated, info = env.step(k_step, state, policy(k_act, state, params), params)
            success = success | (~done & info["success"])
            return (state, done | terminated | truncated, success), info["task_id"]

        init = (state, jnp.bool_(False), jnp.bool_(False))
        (_, _, success), task_ids = jax.lax.scan(body, init, jax.random.split(key, steps))
        return success, task_ids[0]

    run = jax.jit(jax.vmap(run))
    keys = jax.random.split(jax.random.PRNGKey(args.seed), episodes)
    print(f"compiling and running {episodes} episodes of {args.task} ({steps} steps each) ...", flush=True)
    t0 = time.perf_counter()
    jax.block_until_ready(run(keys))
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    success, task_ids = map(np.asarray, jax.block_until_ready(run(keys)))
    elapsed = time.perf_counter() - t0
    print(f"{args.policy} on {args.task}: {episodes} episodes, success {success.mean():.1%} "
          f"({episodes * steps / elapsed:,.0f} env steps/s after {compile_s:.0f} s of compilation)")
    for i, ins in enumerate(env.instructions):
        mask = task_ids == i
        if mask.any():
            print(f"  {ins.text:24s} {success[mask].mean():6.1%} of {mask.sum()}")


if __name__ == "__main__":
    main()
