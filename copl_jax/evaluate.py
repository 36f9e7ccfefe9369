"""Evaluate a trained run: success rate and precision per instruction, mean and std over seeds.

    python -m copl_jax.evaluate run=runs/hunting-copl-focal env=hunting_unseen episodes=100
    python -m copl_jax.evaluate run=experiments/results/multitask_hunting/runs/copl-pretrained-s0/policy.npz

Arguments (``key=value``): run (a run directory, or a policy file written by ``copl_jax.policy.export_policy``),
env (a task set; default: the one it trained on), episodes (per instruction and seed), greedy (true: the most
probable action; default false: sample, as in training), world_seed (terrain pool; default the run's), out (file
stem; default RUN/eval_ENV, or POLICY_eval_ENV beside a policy file), envs (run at once), progress. Writes OUT.md and OUT.csv.
OUT.md's header names what was evaluated (``run``) and the command, their paths relative to the working directory
when inside it, so the report can be pasted from there on another machine.

An instruction's episodes queue through ``envs`` envs (default 25): an env whose episode ended starts the next one,
and the loop stops when the last of the first ``episodes`` episodes started has ended.

Precision follows the paper: for a kill task, kills of the target over kills of any animal; for an item task,
successes over successes plus failures (a wrong item of the domain).
"""

from __future__ import annotations

import csv
import dataclasses
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from copl_jax import cli
from copl_jax.world.env import single_instruction
from copl_jax.world.tasks import TASKS

COMMAND = cli.Command(
    "python -m copl_jax.evaluate", __doc__.splitlines()[0],
    cli.Key("run", cli.Path(exists="any", what="made by python -m copl_jax.train, or a policy .npz"),
            help="a run directory (its newest checkpoint) or a policy file (copl_jax.policy.export_policy)"),
    cli.Key("env", cli.Optional(cli.Choice(*TASKS)), None, "the task set to evaluate on; null: the run's own"),
    cli.Key("episodes", cli.Int(ge=1), 100, "episodes per instruction and seed"),
    cli.Key("greedy", cli.Bool(), False, "the most probable action instead of a sample (training samples)"),
    cli.Key("world_seed", cli.Optional(cli.Int(ge=0)), None, "the terrain pool's seed; null: the run's"),
    cli.Key("out", cli.Optional(cli.Path()), None,
            "file stem of OUT.md and OUT.csv; null: RUN/eval_ENV, or POLICY_eval_ENV beside a policy file"),
    cli.Key("envs", cli.Optional(cli.Int(ge=1)), None, "envs run at once, the episodes queued through them; null: "
            "min(episodes, 25)"),
    cli.Key("progress", cli.Bool(), True, "a progress bar over instructions"),
    examples=("python -m copl_jax.evaluate run=runs/hunting-copl-focal env=hunting_unseen episodes=100",),
)
# Envs the episodes queue through. Few enough that the one long episode of an instruction the agent has mostly
# learnt does not hold many idle envs (the loop runs until the last recorded episode ends), enough to batch well.
EVAL_ENVS = 25


def check_transfer(method: str, trained_env: str, eval_env: str) -> None:
    """A one-hot (or task-free) agent knows only the tasks it trained on."""
    if eval_env not in TASKS:
        raise ValueError(f"unknown env {eval_env!r}; accepted: {', '.join(TASKS)}")
    if method in ("onehot", "single") and eval_env != trained_env:
        raise ValueError(f"method={method} cannot be evaluated on env={eval_env}: its task representation only "
                         f"knows the tasks of env={trained_env}; accepted: env={trained_env} (or train with "
                         f"method=copl, lcrl_t or lcrl_i)")


def outcome_program(trainer, slots: int, episodes: int, steps: int, greedy: bool):
    """A jitted (agent params, key, env params, grounder) -> ``episodes`` episodes as (success, kills, failure,
    length) int arrays [episodes] and the steps run. Env params and grounder are arguments, so every instruction
    of a task set (same shapes) reuses one compiled program.

    The episodes queue through ``slots`` envs: each episode takes its id when it starts (the first ``slots`` at
    step 0, the next ones in slot order as episodes end), and only ids below ``episodes`` are recorded, so the
    sample is the first ``episodes`` episodes started, whatever their lengths (counting the first ones to *end*
    would favour short ones). A slot whose episode ended starts the next at once, so no env idles until the
    slowest one of a round has ended. The loop stops when every recorded episode has ended; ``steps`` (the
    longest step limit) bounds it at (ceil(episodes / slots) + 1) * steps, the worst case of this queue."""
    cap = (-(-episodes // slots) + 1) * steps

    def run(params, key, env_params, grounder):
        stepper = trainer.make_stepper(env_params, grounder)
        stepper.greedy = greedy
        k_reset, k_run = jax.random.split(key)
        carry = stepper.reset(k_reset, slots, stagger=False)
        zeros = jnp.zeros(episodes, jnp.int32)

        def cond(state):
            return (state[0] < cap) & ~jnp.all(state[4])

        def body(state):
            t, carry, ep, next_id, ended, success, kills, failure, length = state
            carry, _, stats, _, _ = stepper.step(params, carry, jax.random.fold_in(k_run, t), None)
            done = stats.done
            # ids >= episodes are out of bounds: "drop" leaves them unrecorded
            length = length.at[ep].add(1, mode="drop")
            kills = kills.at[ep].add(stats.kills.astype(jnp.int32), mode="drop")
            success = success.at[ep].add((done & stats.success).astype(jnp.int32), mode="drop")
            failure = failure.at[ep].add((done & stats.failure).astype(jnp.int32), mode="drop")
            ended = ended.at[jnp.where(done, ep, episodes)].set(True, mode="drop")
            ep = jnp.where(done, next_id + jnp.cumsum(done) - 1, ep)  # the next ids, in slot order
            return t + 1, carry, ep, next_id + done.sum(), ended, success, kills, failure, length

        init = (jnp.int32(0), carry, jnp.arange(slots), jnp.int32(slots), jnp.zeros(episodes, bool),
                zeros, zeros, zeros, zeros)
        t, _, _, _, _, success, kills, failure, length = jax.lax.while_loop(cond, body, init)
        return success, kills, failure, length, t

    return jax.jit(run)


def playing_config(cfg, env: str, num_envs: int, world=None):
    """The config that plays a trained agent of ``cfg`` on ``env`` in ``num_envs`` envs: one seed on one device
    (devices=N would have to divide these envs too), and no intrinsic reward. That reward only trains: the policy
    never sees it, and ND_CLIP's would need the run's novelty predictor, which a policy file does not keep."""
    return dataclasses.replace(cfg, env=env, world=cfg.world if world is None else world, seeds=1, devices=1,
                               reward="sparse", final_slots=1, ppo=dataclasses.replace(
                                   cfg.ppo, num_envs=num_envs, minibatches=1, num_steps=cfg.ppo.chunk_length))


def evaluation_program(cfg, env: str, episodes: int, greedy: bool = False, world_seed: int | None = None,
                       envs: int | None = None):
    """(trainer, program) for evaluating a run of config ``cfg`` on ``env``: a one-seed, one-device trainer whose
    ``num_envs`` are the envs the episodes queue through, and its ``outcome_program``."""
    from copl_jax.train.program import Trainer

    check_transfer(cfg.method, cfg.env, env)
    world = cfg.world if world_seed is None else dataclasses.replace(cfg.world, seed=world_seed)
    if envs is not None and envs < 1:
        raise ValueError(f"envs={envs}; accepted: >= 1 (or None: min(episodes, {EVAL_ENVS}))")
    num_envs = min(episodes, envs or EVAL_ENVS)
    trainer = Trainer(playing_config(cfg, env, num_envs, world), agent_num_tasks=len(TASKS[cfg.env]))
    return trainer, outcome_program(trainer, num_envs, episodes, max(i.max_steps for i in trainer.env.instructions),
                                    greedy)


def evaluate(run: str, env: str = "", episodes: int = 100, greedy: bool = False, world_seed: int | None = None,
             progress: bool = False, envs: int | None = None):
    """Per instruction: success and precision of every seed. ``run`` is a run directory (its newest checkpoint) or
    a policy file (``copl_jax.policy.export_policy``). Returns (rows, config, update); each row also carries the
    env steps run and the wall seconds spent on its instruction."""
    import time

    from tqdm import tqdm

    from copl_jax.policy import load_agent
    from copl_jax.train.rollout import make_grounder

    if episodes < 1:
        raise ValueError(f"episodes={episodes}; accepted: >= 1")
    cfg, params, update = load_agent(run)
    env = env or cfg.env
    trainer, program = evaluation_program(cfg, env, episodes, greedy, world_seed, envs)
    num_envs = trainer.cfg.ppo.num_envs
    seeds = jax.tree.leaves(params)[0].shape[0]
    rows = []
    bar = tqdm(total=len(trainer.env.instructions) * seeds, unit="instruction", disable=not progress,
               desc=f"evaluate {env}", dynamic_ncols=True)
    for t, ins in enumerate(trainer.env.instructions):
        grounder = make_grounder(trainer.grounder.params, (ins,), trainer.grid, cfg.kernel_sigma,
                                 oracle=cfg.grounding == "oracle")
        env_params = single_instruction(trainer.env_params, t)
        for s in range(seeds):
            t0 = time.time()
            # through the host: restored (device-committed) and file (uncommitted) parameters then lower to one
            # program, so a compile cache serves both
            seed_params = jax.tree.map(lambda x, s=s: jnp.asarray(np.asarray(x[s])), params)
            success, kills, failure, length, ran = (np.asarray(o) for o in jax.device_get(
                program(seed_params, jax.random.PRNGKey(1000 * s), env_params, grounder)))
            bar.update(1)
            if ins.kill:
                precision = success.sum() / kills.sum() if kills.sum() else float("nan")
            else:
                decided = success.sum() + failure.sum()
                precision = success.sum() / decided if decided else float("nan")
            rows.append({"instruction": ins.text, "seed": cfg.seed + s, "episodes": len(success),
                         "success": float(success.mean()), "precision": float(precision),
                         "mean_length": float(length.mean()),
                         "env_steps": int(ran) * num_envs,
                         "seconds": round(time.time() - t0, 1)})
    bar.close()
    return rows, cfg, update


def summary_markdown(rows: list[dict], cfg, env: str, update: int, command: str, run: str | None = None) -> str:
    """The report: its header names ``run`` (what was evaluated, as given; by default the run's ``out_dir``)."""
    lines = [f"# Evaluation of `{cli.shown_path(cfg.out_dir) if run is None else run}` on `{env}`", "",
             (f"Trained: env={cfg.env}, method={cfg.method}, reward={cfg.reward}, grounding={cfg.grounding}, "
              f"{update} updates ({update * cfg.steps_per_update:,} env steps per seed). Command: `{command}`"), "",
             "| instruction | success (mean ± std over seeds) | precision | seeds | episodes per seed |",
             "|---|---|---|---|---|"]
    by_ins: dict[str, list[dict]] = {}
    for r in rows:
        by_ins.setdefault(r["instruction"], []).append(r)
    means = []
    for ins, rs in by_ins.items():
        s = np.array([r["success"] for r in rs]) * 100
        p = np.array([r["precision"] for r in rs]) * 100
        means.append((s.mean(), np.nanmean(p) if np.isfinite(p).any() else np.nan))
        lines.append(f"| {ins} | {s.mean():.1f} ± {s.std():.1f} % | "
                     + (f"{np.nanmean(p):.1f} ± {np.nanstd(p):.1f} %" if np.isfinite(p).any() else "n/a (no kills)")
                     + f" | {len(rs)} | {rs[0]['episodes']} |")
    precisions = [m[1] for m in means if np.isfinite(m[1])]
    lines.append(f"| *average* | {np.mean([m[0] for m in means]):.1f} % | "
                 + (f"{np.mean(precisions):.1f} %" if precisions else "n/a") + " | | |")
    return "\n".join(lines) + "\n"


PATH_KEYS = ("run", "out")


def command_line(argv: list[str]) -> str:
    """The command as the report shows it: ``run=`` and ``out=`` relative to the working directory when inside it."""
    items = []
    for item in argv:
        key, eq, value = item.partition("=")
        if eq and key in PATH_KEYS and value.strip().lower() not in ("", "null", "none"):
            item = f"{key}={cli.shown_path(value)}"
        items.append(item)
    return " ".join(["python -m copl_jax.evaluate", *items])


def main(argv: list[str] | None = None) -> None:
    args = COMMAND.parse(argv)
    with cli.user_errors():
        rows, cfg, update = evaluate(args.run, args.env or "", args.episodes, args.greedy, args.world_seed,
                                     progress=args.progress, envs=args.envs)
        env = args.env or cfg.env
        run = Path(args.run)
        out = Path(args.out or (run.parent / f"{run.stem}_eval_{env}" if run.is_file() else run / f"eval_{env}"))
        command = command_line(sys.argv[1:] if argv is None else argv)
        out.with_suffix(".md").write_text(summary_markdown(rows, cfg, env, update, command, cli.shown_path(args.run)))
        with open(out.with_suffix(".csv"), "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
            w.writeheader()
            w.writerows(rows)
    print(out.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
