"""Time from the command to the first PPO update of the default training program, cold (empty XLA cache) and warm
(a restart: the persistent cache holds the programs), with the init and chunk programs compiled side by side
(``Trainer.compile``, the default) or one after the other.

    python -m benchmarks.bench_startup [env=hunting] [modes=cold-parallel,cold-serial,warm] [repeats=1]
        [overrides=key=value,...]
    python -m benchmarks.bench_startup --help     # every key

Each measurement is a fresh Python process (imports and all), timed by this script from spawn to the end of the
first update, with its phases: imports, building the Trainer (terrain pools, grounding weights, text side),
compile, init, first update. "cold" points JAX's persistent cache at an empty directory; "warm" at the one the
cold run just filled. Issue 6's goal: at most 60 s from the command to the first update.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time

from benchmarks.common import machine, write_results
from copl_jax import cli

MODES = ("cold-parallel", "cold-serial", "warm")

CHILD = r"""
import json, os, resource, sys, time
t0 = float(sys.argv[1])
marks, cpu = {}, {}
def mark(name):  # wall seconds since spawn, and this process's CPU seconds (all threads) so far
    marks[name] = time.time() - t0
    r = resource.getrusage(resource.RUSAGE_SELF)
    cpu[name] = r.ru_utime + r.ru_stime
os.environ["COPL_JAX_CACHE"] = sys.argv[2]
import jax
from copl_jax.train import Trainer, run_config
from copl_jax.train.run import enable_compilation_cache
enable_compilation_cache()  # as the command line does
mark("imports")
cfg = run_config([f"env={sys.argv[3]}", "progress=false", "out_dir=/tmp/copl_bench_startup", *sys.argv[5:]])
trainer = Trainer(cfg)
mark("trainer")
seconds = trainer.compile(parallel=sys.argv[4] == "parallel")
mark("compile")
runner = trainer.init_seeds()
jax.block_until_ready(runner)
mark("init")
runner, metrics = trainer.chunk(runner)
jax.block_until_ready(metrics)
mark("first_update")
print("RESULT " + json.dumps({"marks": marks, "cpu": cpu, "compile_s": seconds}))
"""


def measure(env: str, cache: str, parallel: bool, overrides: list[str]) -> dict:
    t0 = time.time()
    out = subprocess.run([sys.executable, "-c", CHILD, str(t0), cache, env, "parallel" if parallel else "serial",
                          *overrides], capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"the measured process failed:\n{out.stderr[-3000:]}")
    line = next(x for x in out.stdout.splitlines() if x.startswith("RESULT "))
    return json.loads(line[len("RESULT "):])


COMMAND = cli.Command(
    "python -m benchmarks.bench_startup", __doc__.split("\n\n")[0],
    cli.Key("env", cli.Str(nonempty=True), "hunting", "the training run's env= (task or task set)"),
    cli.Key("modes", cli.List(cli.Choice(*MODES), nonempty=True), MODES,
            "measurements in this order; warm reuses the cache of the cold mode before it"),
    cli.Key("repeats", cli.Int(ge=1), 1, "times through the modes (medians are reported)"),
    cli.Key("overrides", cli.List(cli.Str()), (),
            "extra key=value overrides of the training config, comma-separated (e.g. a quick check: "
            "num_envs=4,ppo.num_steps=10,ppo.minibatches=2)"),
    examples=("python -m benchmarks.bench_startup modes=cold-parallel,warm repeats=3",
              "python -m benchmarks.bench_startup modes=cold-parallel overrides=num_envs=4,ppo.num_steps=10,"
              "ppo.minibatches=2,ppo.epochs=1"),
)


def main(argv=None):
    args = COMMAND.parse(argv)
    if args.modes[0] == "warm":  # refused before anything runs (a later warm has a cold mode before it)
        COMMAND.refuse(f"modes={cli.show(args.modes)}: mode warm needs a cold mode before it (it reuses that cache)")
    rows: dict[str, list[dict]] = {}
    for _ in range(args.repeats):
        warm_cache = None
        for mode in args.modes:
            if mode == "warm":
                if warm_cache is None:
                    raise SystemExit("mode warm needs a cold mode before it (it reuses that cache)")
                cache = warm_cache
            else:
                cache = tempfile.mkdtemp(prefix="copl_xla_cache_")
                warm_cache = cache
            overrides = [o for o in args.overrides if o]
            rows.setdefault(mode, []).append(measure(args.env, cache, mode != "cold-serial", overrides))
            print(mode, rows[mode][-1], flush=True)
    phases = ("imports", "trainer", "compile", "init", "first_update")
    lines = [f"# Startup: command to first update (env={args.env}, default config)", "",
             f"Machine: {machine()}. Command: `python -m benchmarks.bench_startup env={args.env} modes="
             f"{cli.show(args.modes)} repeats={args.repeats}"
             + (f" overrides={cli.show(args.overrides)}" if args.overrides else "")
             + "`", "",
             "Seconds since the process was spawned at the end of each phase (median over repeats), each program's "
             "compile end, and the process's CPU seconds (both cores) building the Trainer and compiling.", "",
             "| mode | imports | + Trainer built | + compiled | + init ran | + first update | compile: chunk, init "
             "| CPU s: Trainer, compile |",
             "|---|---|---|---|---|---|---|---|"]
    for mode, rs in rows.items():
        med = {p: statistics.median(r["marks"][p] for r in rs) for p in phases}
        comp = rs[-1]["compile_s"]
        # CPU seconds of both cores together: less sensitive than wall time to a noisy neighbour on a shared VM
        cpu_trainer = statistics.median(r["cpu"]["trainer"] - r["cpu"]["imports"] for r in rs)
        cpu_compile = statistics.median(r["cpu"]["compile"] - r["cpu"]["trainer"] for r in rs)
        lines.append(f"| {mode} | " + " | ".join(f"{med[p]:.1f}" for p in phases)
                     + f" | {comp.get('chunk', float('nan')):.1f}, {comp.get('init', float('nan')):.1f} "
                     + f"| {cpu_trainer:.1f}, {cpu_compile:.1f} |")
    lines += ["", "Goal (issue 6): at most 60 s from the command to the first update.", ""]
    md = "\n".join(lines)
    print(md)
    write_results("startup", {"machine": machine(), "args": dict(args), "rows": rows}, md)


if __name__ == "__main__":
    main()
