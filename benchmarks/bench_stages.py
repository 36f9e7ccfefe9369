"""Stage throughput: env steps/s of each stage of the COPL loop at 1, 8, 64 and 256 envs, default resolution,
next to Craftax-Classic-Symbolic and Craftax-Classic-Pixels (random policy, 64 envs) and a whole pixel PPO trainer
on Craftax-Classic-Pixels (64 envs) in the same interleaved run.

    python -m benchmarks.bench_stages [envs=1,8,64,256] [env_steps=2048] [repeats=3] [memory=xla]
        [craftax_ppo_envs=64] [craftax_ppo_config=epochs=8,...] [craftax=false] [craftax_ppo=false]
    python -m benchmarks.bench_stages --help     # every key

Stages (task set ``hunting``, random policy, auto-reset, everything in one jitted ``lax.scan`` of vmapped steps):
  world      (a) the world step only (no rendering)
  render     (b) + first-person RGB in every observation (consumed, so it cannot be optimised away); through
             ``VoxelWorld.step``, which renders once per step (final_rgb=true: also the pre-reset frame, twice)
  grounding  (c) + the grounding forward on every frame: ``clip.encode_frames`` (ViT + MaskCLIP readout + temporal
             model), ``task_confidence_maps`` for the env's task target, ``confidence.denoise``; shipped weights,
             target embeddings computed once outside the step; in slices of the trainer's ``GROUNDING_CHUNK`` envs
             (``lax.map``), as the rollout runs it
  rollout    (d) + focal reward and policy forward: the full rollout          } the trainer's own programs
  train      (e) the full training program (rollout + PPO update)            } (benchmarks/train_programs.py)
  grounding-chunkN  experiment, not in the default list: (c) with the forward as ``lax.map`` over N-env slices
             (grounding-chunk0: the whole batch in one forward)
  train:K=V+K=V  experiment: (e) with the trainer's config changed by these ``key=value`` overrides (e.g.
             ``train:ppo.epochs=4``), timed beside ``train`` in the same run
  world:K=V+K=V, render:K=V+K=V  experiment: (a) or (b) with another task set (``task=harvest``) or other
             ``make`` settings (``render:image_height=80+image_width=128``: 4x the pixels), timed beside the default

Beside the stages, unless craftax=false: Craftax-Classic-Symbolic and -Pixels, random policy, 64 envs (the
environments' speed), and "Craftax-Classic-Pixels PPO" at craftax_ppo_envs= (a whole trainer in PureJaxRL's
shape, benchmarks/craftax_ppo.py: one call = one update, the same env steps per call as stage (e) at that env
count, so the table compares a trainer with a trainer; craftax_ppo=false leaves it out).

Each timed call runs about ``env_steps=`` env steps (scan length ``env_steps // envs``, clamped to
[min_steps=, max_steps=]). Reported per configuration: median env steps/s over ``repeats=`` interleaved runs,
the ratio to both Craftax baselines, trace+lower and XLA compile seconds, the first call (compile + first run), and
peak memory: ``memory=xla`` (default, cheap) is XLA's buffer assignment of the compiled program (arguments +
outputs + temporaries: the device memory the executable needs, not the process's footprint); ``memory=rss``
also runs every configuration once in a fresh subprocess and reports its peak RSS (and the device allocator's
peak on GPU): the honest "within 8 GB" figure, at the price of compiling everything twice.
Writes benchmarks/results/stages.{json,md}.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import sys

if "memory=rss" in sys.argv or any(a.startswith("measure_one=") for a in sys.argv):
    # peak-memory children beside a parent: on a GPU neither may grab 75% of the device up front
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from benchmarks.common import (child_measure, compile_note, craftax_rollout, interleaved_compiled,  # noqa: E402
                               key_args, machine, max_rss_bytes, memory_cell, memory_in_subprocess,
                               print_child_result, random_rollout, round_steps, uniform_multidiscrete,
                               timing_keys, write_results)
from copl_jax import cli  # noqa: E402
from copl_jax.grounding.vit import VIT_CONFIGS  # noqa: E402
from copl_jax.world import ACTION_DIMS, make  # noqa: E402

MODULE = "benchmarks.bench_stages"  # what memory=rss runs again, once per configuration
TASK = "hunting"
CRAFTAX_ENVS = 64
BASE_STAGES = ("world", "render", "grounding")
TRAINER_STAGES = ("rollout", "train")
CRAFTAX = {"Craftax-Classic-Symbolic": ("Craftax-Classic-Symbolic-v1", False),
           "Craftax-Classic-Pixels": ("Craftax-Classic-Pixels-v1", True)}
CRAFTAX_PPO = "Craftax-Classic-Pixels PPO"  # rows "Craftax-Classic-Pixels PPO @ N envs"


# ------------------------------------------------------------------------------------------------- stages (a)-(c)
FINAL_RGB = [False]  # set by final_rgb=true: stages (b) and (c) also render each pre-reset frame (two renders a step)


def _make(task, **make_kw):
    env, params = make(task, **make_kw)
    if not FINAL_RGB[0]:
        return env, params

    class FinalRgb:  # VoxelWorld.step with final_rgb=True: two renders a step
        reset = staticmethod(env.reset)

        @staticmethod
        def step(key, state, action, params):
            return env.step(key, state, action, params, final_rgb=True)

    return FinalRgb(), params


def world_rollout(num_envs: int, num_steps: int, task: str = TASK, **make_kw):
    """(a) jitted (key) -> scalar: the world step alone, random policy, auto-reset."""
    env, params = make(task, **make_kw)
    return random_rollout(env, params, num_envs, num_steps, uniform_multidiscrete(ACTION_DIMS))


def render_rollout(num_envs: int, num_steps: int, task: str = TASK, **make_kw):
    """(b) jitted (key) -> scalar: world step with first-person RGB in every observation, observations consumed."""
    env, params = _make(task, render=True, **make_kw)
    return random_rollout(env, params, num_envs, num_steps, uniform_multidiscrete(ACTION_DIMS), consume_obs=True)


def variant_settings(stage: str, spec: str) -> tuple[str, dict]:
    """``"task=harvest+image_height=80"`` -> (task set, ``make`` overrides) for a ``world:...``/``render:...`` stage;
    values take the type of the ``WorldConfig`` field they set."""
    from copl_jax.world.env import WorldConfig

    types = {f.name: type(f.default) for f in dataclasses.fields(WorldConfig)
             if f.name != "render" and type(f.default) in (bool, int, float, str)}
    task, settings = TASK, {}
    for item in filter(None, spec.split("+")):
        key, sep, value = item.partition("=")
        if not sep or (key != "task" and key not in types):
            raise SystemExit(f"stage {stage!r}: {item!r}; accepted: task=TASK_SET or KEY=VALUE with KEY one of "
                             f"{', '.join(sorted(types))}")
        if key == "task":
            task = value
        elif types[key] is bool:
            if value not in ("true", "false"):
                raise SystemExit(f"stage {stage!r}: {item!r}; accepted: {key}=true or {key}=false")
            settings[key] = value == "true"
        else:
            try:
                settings[key] = types[key](value)
            except ValueError:
                kind = {int: "an integer", float: "a number"}.get(types[key], "a string")
                raise SystemExit(f"stage {stage!r}: {item!r}; accepted: {kind} for {key}") from None
    return task, settings


def load_grounding(vit_config=None, seed: int = 0):
    """The shipped grounding weights, or (``vit_config`` given) fresh weights with that image tower: speed only."""
    from copl_jax.grounding import clip
    from copl_jax.grounding.pretrained import load_pretrained

    if vit_config is None:
        return load_pretrained()
    return clip.init_grounding(jax.random.PRNGKey(seed), clip.GroundingConfig(image=vit_config))


def grounding_step_fn(gparams, words):
    """(rgb uint8[B, H, W, 3], task_id int[B]) -> scalar that consumes the image embedding, the raw confidence map
    and the denoised (reward) map of every env: what the rollout computes from each frame before the policy."""
    from copl_jax.grounding import clip
    from copl_jax.grounding.confidence import denoise

    def ground(rgb, task_id):
        image_emb, patch_emb = clip.encode_frames(gparams, rgb)
        maps = jax.vmap(clip.task_confidence_maps, in_axes=(0, None, 0))(patch_emb, words, task_id)
        reward_map = denoise(*maps)
        return image_emb.sum() + maps.confidence.sum() + reward_map.sum()

    return ground


def grounding_rollout(num_envs: int, num_steps: int, task: str = TASK, gparams=None, vit_config=None,
                      pad_to=None, chunk: int | None = None, **make_kw):
    """(c) jitted (key) -> scalar: world + render + grounding forward on every frame.

    ``gparams`` defaults to the shipped weights (or fresh ones for ``vit_config``); ``pad_to`` (H, W) zero-pads
    the rendered frame at the bottom/right for a ViT whose input size the render size does not divide; the forward
    runs as ``lax.map`` over slices of ``chunk`` envs (default: the trainer's ``GROUNDING_CHUNK``; 0 or a count
    that does not divide ``num_envs``: the whole batch at once)."""
    from copl_jax.grounding import clip
    from copl_jax.train.rollout import GROUNDING_CHUNK

    chunk = GROUNDING_CHUNK if chunk is None else chunk

    env, params = _make(task, render=True, **make_kw)
    if gparams is None:
        gparams = load_grounding(vit_config)
    # the text side, once per task set, outside the step
    words = clip.target_embeddings(gparams, [instruction.target_word for instruction in env.instructions])
    ground = grounding_step_fn(gparams, words)
    sample = uniform_multidiscrete(ACTION_DIMS)

    def run(key):
        keys = jax.random.split(key, num_envs)
        _, state = jax.vmap(env.reset, in_axes=(0, None))(keys, params)

        def body(state, k):
            k_act, k_step = jax.random.split(k)
            obs, state, reward, *_ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(k_step, num_envs), state, sample(jax.random.split(k_act, num_envs)), params)
            rgb = obs.rgb
            task_id = obs.task_id
            if pad_to is not None:
                h, w = rgb.shape[-3:-1]
                rgb = jnp.pad(rgb, ((0, 0), (0, pad_to[0] - h), (0, pad_to[1] - w), (0, 0)))
            if chunk and num_envs > chunk and num_envs % chunk == 0:
                xs = (rgb.reshape(num_envs // chunk, chunk, *rgb.shape[1:]),
                      task_id.reshape(num_envs // chunk, chunk))
                return state, reward.sum() + jax.lax.map(lambda x: ground(*x), xs).sum()
            return state, reward.sum() + ground(rgb, task_id)

        state, totals = jax.lax.scan(body, state, jax.random.split(key, num_steps))
        return totals.sum()

    return jax.jit(run)


# ------------------------------------------------------------------------------------------------- (d), (e)
# Every stage builder returns (jitted fn, args_fn, env_steps_per_call), where ``fn(*args_fn(i))`` runs the stage
# for about ``num_envs * num_steps`` env steps and returns any array (it is block_until_ready'd); ``args_fn(i)``
# gives the arguments of call i (``common.key_args``: a fresh PRNG key; or a train state with a fresh key), and
# ``env_steps_per_call`` is the exact count (for "train": rollout length x envs). The setup (params, optimiser
# state, target embeddings) stays outside fn, as in the trainer. ``fn`` is compiled ahead of time with
# ``fn.lower(*args_fn(0)).compile()``, so it must be a ``jax.jit`` function. None: the stage is skipped.

TRAIN_IMPORT_ERROR: list[str] = []


def _train_programs():
    """``benchmarks.train_programs`` if the trainer imports (None otherwise, the reason kept in TRAIN_IMPORT_ERROR
    for the table: a trainer that is half-edited must not stop stages (a)-(c))."""
    try:
        return importlib.import_module("benchmarks.train_programs")
    except Exception as e:  # noqa: BLE001
        if not TRAIN_IMPORT_ERROR:
            TRAIN_IMPORT_ERROR.append(f"{type(e).__name__}: {e}")
        return None


# vit=NAME: stages (c)-(e) with fresh (untrained) weights of that image tower instead of the shipped ones, for
# the speed of a cheaper model before anyone pretrains it; set by main(): [config name, weights directory]
FRESH_VIT: list = [None, None]


def fresh_weights_dir(name: str) -> str:
    """A temporary weights directory holding freshly initialised ``GROUNDING_CONFIGS[name]`` (speed only)."""
    import tempfile

    from copl_jax.grounding import clip
    from copl_jax.grounding.pretrained import save_pretrained

    directory = tempfile.mkdtemp(prefix="copl_fresh_vit_")
    params = clip.init_grounding(jax.random.PRNGKey(0), clip.GROUNDING_CONFIGS[name])
    save_pretrained(params, directory, {"command": f"bench_stages vit={name} (fresh weights, speed only)"})
    return directory


def rollout_stage(num_envs: int, num_steps: int):
    """(d) world + render + grounding + focal reward + policy forward (PPO-GRU acting), no update: the trainer's
    rollout (default config: hunting, shipped grounding weights, focal reward)."""
    programs = _train_programs()
    return None if programs is None else programs.rollout_program(num_envs, num_steps, FRESH_VIT[1])


def train_stage(num_envs: int, num_steps: int, overrides: tuple[str, ...] = ()):
    """(e) the full training program: ``num_steps`` is the rollout length; one call = one PPO update (rollout scan
    + GAE + PPO epochs); ``overrides``: config changes (stage ``train:k=v+k=v``)."""
    programs = _train_programs()
    return None if programs is None else programs.train_program(num_envs, num_steps, FRESH_VIT[1], overrides)


def craftax_ppo_stage(num_envs: int, num_steps: int, ppo_config: str = ""):
    """A PureJaxRL-shaped pixel PPO trainer on Craftax-Classic-Pixels: one call = one update of ``num_envs`` x the
    rollout length stage (e) runs at this env count; ``ppo_config``: "KEY=VALUE,..." changes to its defaults."""
    from benchmarks import craftax_ppo

    cfg = craftax_ppo.parse_overrides(ppo_config)
    return craftax_ppo.bench_program(num_envs, round_steps(num_envs, num_steps), cfg)


TRAINER_BUILDERS = {"rollout": rollout_stage, "train": train_stage}
BUILDERS = {"world": world_rollout, "render": render_rollout, "grounding": grounding_rollout}


def scan_steps(num_envs: int, env_steps: int, lo: int, hi: int) -> int:
    return int(min(hi, max(lo, env_steps // num_envs)))


def build(label: str, args):
    """label -> (jitted fn, args_fn, env steps per call), or None (the trainer's programs did not import)."""
    if label in CRAFTAX:
        name, pixels = CRAFTAX[label]
        steps = scan_steps(CRAFTAX_ENVS, args.env_steps, args.min_steps, args.max_steps)
        return craftax_rollout(CRAFTAX_ENVS, steps, name, consume_obs=pixels), key_args, CRAFTAX_ENVS * steps
    stage, envs = label.split(" @ ")
    envs = int(envs.split()[0])
    steps = scan_steps(envs, args.env_steps, args.min_steps, args.max_steps)
    if stage == CRAFTAX_PPO:
        return craftax_ppo_stage(envs, steps, args.craftax_ppo_config)
    if stage in TRAINER_BUILDERS:
        return TRAINER_BUILDERS[stage](envs, steps)
    if stage.startswith("train:"):  # a trade-off timed beside the default: "train:ppo.epochs=4+final_slots=2"
        return train_stage(envs, steps, tuple(stage[len("train:"):].split("+")))
    if stage.startswith(("world:", "render:")):  # "world:task=harvest", "render:image_height=80+image_width=128"
        base, _, spec = stage.partition(":")
        task, settings = variant_settings(stage, spec)
        return BUILDERS[base](envs, steps, task, **settings), key_args, envs * steps
    if stage.startswith("grounding"):  # "grounding" (the trainer's chunk) or "grounding-chunkN"
        chunk = int(stage[len("grounding-chunk"):]) if stage != "grounding" else None
        vit = {"vit_config": VIT_CONFIGS[FRESH_VIT[0]]} if FRESH_VIT[0] else {}
        return grounding_rollout(envs, steps, chunk=chunk, **vit), key_args, envs * steps
    return BUILDERS[stage](envs, steps), key_args, envs * steps


def labels(args) -> list[str]:
    out = [f"{stage} @ {n} envs" for stage in args.stages for n in args.envs]
    if args.craftax:
        out += list(CRAFTAX)
        if args.craftax_ppo:
            out += [f"{CRAFTAX_PPO} @ {n} envs" for n in args.craftax_ppo_envs]
    return out


def child_args(args) -> list[str]:
    """The keys a memory=rss child needs beside its ``measure_one=LABEL`` (the label carries stage and envs)."""
    return ([f"env_steps={args.env_steps}", f"min_steps={args.min_steps}", f"max_steps={args.max_steps}",
             f"craftax_ppo_config={args.craftax_ppo_config}"]
            + (["final_rgb=true"] if args.final_rgb else []) + ([f"vit={args.vit}"] if args.vit else []))


def trainer_against_trainer(rows: dict) -> dict:
    """{env count: {"copl_jax": stage (e)'s env steps/s, "craftax_ppo": the Craftax trainer's, "ratio"}} wherever
    both ran at that env count."""
    out = {}
    for label, r in rows.items():
        if label.startswith(CRAFTAX_PPO + " @ "):
            n = label.split(" @ ")[1].split()[0]
            train = rows.get(f"train @ {n} envs")
            if train:
                out[n] = {"copl_jax": train["rate"], "craftax_ppo": r["rate"], "ratio": train["rate"] / r["rate"]}
    return out


COMMAND = cli.Command(
    "python -m benchmarks.bench_stages", __doc__.split("\n\n")[0],
    cli.Key("envs", cli.List(cli.Int(ge=1), nonempty=True), (1, 8, 64, 256), "env counts"),
    cli.Key("stages", cli.List(cli.Str(nonempty=True), nonempty=True), BASE_STAGES + TRAINER_STAGES,
            "world,render,grounding,rollout,train (rollout and train are skipped if the trainer does not import); "
            "grounding-chunkN: (c) with the forward as lax.map over N-env slices; train:K=V+K=V: (e) with these config "
            "overrides; world:K=V+K=V, render:K=V+K=V: (a), (b) with task=TASK_SET or these make() settings "
            "(experiments)"),
    *timing_keys("configuration"),
    cli.Key("craftax", cli.Bool(), True, "false: no Craftax rows (baselines and PPO trainer)"),
    cli.Key("craftax_ppo_envs", cli.List(cli.Int(ge=1)), (64,), "env counts of the Craftax-Classic-Pixels PPO trainer"),
    cli.Key("craftax_ppo_config", cli.Str(), "",
            "KEY=VALUE,... changes to the Craftax PPO trainer's defaults, Craftax's baselines' (e.g. "
            "epochs=8,minibatches=4: the copl_jax trainer's); see benchmarks/craftax_ppo.py"),
    cli.Key("craftax_ppo", cli.Bool(), True, "false: the Craftax baselines without the trainer"),
    cli.Key("final_rgb", cli.Bool(), False,
            "stages (b), (c): VoxelWorld.step(final_rgb=True), which also renders each pre-reset frame (two renders "
            "a step)"),
    cli.Key("vit", cli.Optional(cli.Choice(*sorted(VIT_CONFIGS))), None,
            "stages (c)-(e) with FRESH weights of this image tower (speed only, untrained); results go to "
            "stages_vit_<name>.{json,md}"),
    cli.Key("out", cli.Optional(cli.Str()), None, "results file stem under benchmarks/results/; null: stages"),
    cli.Key("measure_one", cli.Optional(cli.Str()), None,
            "internal: the child process of memory=rss measures this one configuration (a row label)"),
    examples=("python -m benchmarks.bench_stages envs=64 craftax_ppo=false",
              "python -m benchmarks.bench_stages envs=64 stages=train,train:ppo.epochs=4 out=stages_ppo_epochs",
              "python -m benchmarks.bench_stages envs=64 stages=world,world:task=harvest,render craftax_ppo=false "
              "out=stages_world"),
)


def main(argv=None):
    args = COMMAND.parse(argv)
    if args.craftax and args.craftax_ppo:
        from benchmarks.craftax_ppo import parse_overrides

        try:  # a bad craftax_ppo_config= fails here, before anything compiles
            parse_overrides(args.craftax_ppo_config)
        except ValueError as e:
            COMMAND.refuse(str(e))
    FINAL_RGB[0] = args.final_rgb
    if args.vit:
        FRESH_VIT[:] = [args.vit, fresh_weights_dir(args.vit)]

    if args.measure_one:  # child of memory=rss
        rss0 = max_rss_bytes()
        built = build(args.measure_one, args)
        if built is None:
            print_child_result({"error": "stage not available"})
            return
        fn, args_fn, _ = built
        print_child_result(child_measure(fn, args_fn, rss0))
        return

    fns, skipped = {}, []
    for label in labels(args):
        built = build(label, args)
        if built is None:
            skipped.append(label)
        else:
            fns[label] = built
    rows = interleaved_compiled(fns, args.repeats, args.min_call_s, args.compile_workers)
    if args.memory == "rss":
        for label in fns:
            rows[label]["subprocess"] = memory_in_subprocess(MODULE, label, child_args(args))

    sym = rows.get("Craftax-Classic-Symbolic", {}).get("rate")
    pix = rows.get("Craftax-Classic-Pixels", {}).get("rate")
    for r in rows.values():
        r["x_symbolic"] = r["rate"] / sym if sym else None
        r["x_pixels"] = r["rate"] / pix if pix else None

    versus = trainer_against_trainer(rows)
    show = cli.show
    craftax = (" craftax=false" if not args.craftax else " craftax_ppo=false" if not args.craftax_ppo else
               f" craftax_ppo_envs={show(args.craftax_ppo_envs)}"
               + (f" craftax_ppo_config={args.craftax_ppo_config}" if args.craftax_ppo_config else ""))
    command = (f"python -m benchmarks.bench_stages envs={show(args.envs)} stages={show(args.stages)} env_steps="
               f"{args.env_steps} min_steps={args.min_steps} max_steps={args.max_steps} repeats={args.repeats} "
               f"min_call_s={cli.show(args.min_call_s)} memory={args.memory} compile_workers={args.compile_workers}"
               + craftax
               + (" final_rgb=true" if args.final_rgb else "") + (f" vit={args.vit}" if args.vit else "")
               + (f" out={args.out}" if args.out else ""))
    mem_head = "peak RSS, fresh process (device peak)" if args.memory == "rss" else "XLA memory (args+out+temp)"
    lines = [
        f"# Stage throughput (task set {TASK}, random policy, auto-reset, default resolution)", "",
        f"Machine: {machine()}. Command: `{command}`", "",
        f"Median of {args.repeats} interleaved runs; Craftax baselines (random policy) at {CRAFTAX_ENVS} envs in "
        "the same run; the Craftax PPO trainer does the same env steps per call as stage (e) at its env count."
        + (f" Programs XLA-compiled {args.compile_workers} at a time (each compile time measured beside the others)."
           if args.compile_workers > 1 else ""), "",
        *([f"Stages (c)-(e) run FRESH, untrained weights of the `{args.vit}` image tower: speed figures only; "
           "nothing here says how well that model grounds.", ""] if args.vit else []),
        f"| stage @ envs | env steps/s | x Craftax-Pixels | x Craftax-Symbolic | runs | compile s (trace+lower, XLA) "
        f"| first call s | {mem_head} |",
        "|---|---|---|---|---|---|---|---|"]
    for label, r in rows.items():
        runs = ", ".join(f"{x:,.0f}" for x in r["runs"])
        xp = f"{r['x_pixels']:.2f}" if r["x_pixels"] is not None else "n/a"
        xs = f"{r['x_symbolic']:.2f}" if r["x_symbolic"] is not None else "n/a"
        mem = memory_cell(r, args.memory)
        lines.append(f"| {label} | {r['rate']:,.0f} | {xp} | {xs} | {runs} | {compile_note(r)} | "
                     f"{r['first_call_s']:.1f} | {mem} |")
    if versus:
        lines += ["", "Trainer against trainer (the same env steps per update): " + "; ".join(
            f"at {n} envs copl_jax's training program {v['copl_jax']:,.0f} env steps/s, the Craftax-Classic-Pixels "
            f"PPO trainer {v['craftax_ppo']:,.0f}: **{v['ratio']:.2f}x**" for n, v in versus.items()) + "."]
    if skipped:
        why = f" (import failed: {TRAIN_IMPORT_ERROR[0]})" if TRAIN_IMPORT_ERROR else ""
        lines += ["", f"Not built (the trainer's programs, benchmarks/train_programs.py{why}): " + ", ".join(skipped)]
    lines += ["", "Goals (issue 6): the full training program >= 1.0x Craftax-Classic-Pixels; <= 60 s to the first "
              "update; 256 envs within 8 GB.", ""]
    md = "\n".join(lines)
    print(md)
    stem = args.out or "stages" + (f"_vit_{args.vit.replace('/', '_')}" if args.vit else "")
    write_results(stem, {"machine": machine(), "args": dict(args), "results": rows, "skipped": skipped,
                         "trainer_against_trainer": versus}, md)


if __name__ == "__main__":
    main()
