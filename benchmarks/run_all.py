"""Run every benchmark of the suite with settings sized to finish in under 15 minutes on the project's 2-core
machine, and collect their Markdown into benchmarks/results/summary.md under the machine line. From the
repository root:

    python -m benchmarks.run_all                  # the suite (SUITE below), results in benchmarks/results/
    python -m benchmarks.run_all quick=true       # smoke test: tiny settings, results in /tmp/copl_bench_quick/
    python -m benchmarks.run_all only=stages,roofline results=/tmp/r
    python -m benchmarks.run_all dry_run=true     # print each script's command line, run nothing
    python -m benchmarks.run_all --help           # every key

SUITE is the supported set: the scripts it names are kept working and their figures current
(docs/performance.md); benchmarks/probes/ holds one-off questions outside it.

Each script runs in its own process, one after the other (timings never overlap), with its log in
``results/logs/``. The scripts share a persistent XLA compilation cache (``cache_dir=``, kept between runs;
``cold=true`` empties it first, ``cache=false`` turns it off). The suite compiles about 40 programs, and on the
2-core machine compiling them cold takes longer than all the timing together (bench_stages alone: 22 programs, ~13 min),
so only a run with a warm cache fits the 15-minute goal; the summary says which kind of run it was. Compile times
marked "(cached)" are cache hits; the honest cold figures come from a ``cold=true`` run and from bench_startup
(which always uses its own caches: command to first update, cold and warm). bench_stages and bench_scaling compile
``COMPILE_WORKERS`` programs at a time in threads (XLA compiles without the GIL), which shortens a cold run but
measures each compile beside another one. Nothing here is CPU-specific: on a GPU the same command runs the same
suite (GPU memory preallocation is switched off so that peak-memory figures mean something and a child can
measure memory beside its parent).
"""

from __future__ import annotations

import datetime
import json
import os
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tqdm import tqdm

from copl_jax import cli

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent  # the children run as ``python -m benchmarks.NAME`` from here
DEFAULT_CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "copl_jax" / "bench_xla"
COMPILE_WORKERS = str(min(4, os.cpu_count() or 1))

# name -> (module under benchmarks/, ``key=value`` items for the suite, items for quick=true, result file stem).
# The order matters: bench_stages first (cold compiles), and bench_scaling's default points at the same scan length
# (8 steps at 64 envs) so that it reuses bench_stages' programs. 512 env steps a call (8 steps at 64 envs; at least 4
# steps, so 1,024 at 256 envs; the trainer's rollout, and the Craftax PPO trainer's beside it, round up to 10 steps):
# at 1,024 a warm suite took ~18 min (docs/performance.md).
SUITE = {
    "stages": ("bench_stages", ["envs=1,8,64,256", "env_steps=512", "repeats=3", f"compile_workers={COMPILE_WORKERS}",
                                "craftax_ppo_envs=64"],
               ["envs=2,8", "env_steps=16", "min_steps=2", "repeats=1", "craftax_ppo_envs=8"], "stages"),
    "roofline": ("bench_roofline", ["repeats=5", "calls=4"],
                 ["repeats=1", "calls=1", "matmul=512", "matmul_calls=1", "batch=8", "big_batch=0"], "roofline"),
    "render": ("bench_render", ["envs=64", "frames=8", "repeats=3", "craftax=false"],
               ["envs=4", "frames=1", "repeats=1", "craftax=false"], "render"),
    "scaling": ("bench_scaling", ["factors=envs,resolution,vit,world", "stage=render", "envs=64,256,1024",
                                  "resolutions=1x,2x,4x", "world_sizes=64,128",
                                  "vits=64x2,128x3,96x6,96x3/p8,80x128/p8", "env_steps=512", "repeats=3",
                                  f"compile_workers={COMPILE_WORKERS}"],
                ["factors=envs,vit", "stage=world", "envs=8,16", "vits=64x2", "vit_batch=4", "env_steps=16",
                 "min_steps=2", "repeats=1"], "scaling"),
    # its own caches (cold = empty), so its place in the order does not matter
    "startup": ("bench_startup", ["modes=cold-parallel,warm"],
                ["modes=cold-parallel", "overrides=num_envs=4,ppo.num_steps=10,ppo.minibatches=2,ppo.epochs=1"],
                "startup"),
}
COMMAND = cli.Command(
    "python -m benchmarks.run_all",
    "Run every benchmark of the suite with settings sized to finish in under 15 minutes on the project's 2-core "
    "machine, and collect their Markdown into benchmarks/results/summary.md under the machine line (run it from the "
    "repository root). Each script runs in its own process, one after the other, with its log in results/logs/.",
    cli.Key("quick", cli.Bool(), False, "tiny settings, to check the scripts run"),
    cli.Key("results", cli.Optional(cli.Path()), None,
            "result folder; null: benchmarks/results, or /tmp/copl_bench_quick with quick=true"),
    cli.Key("only", cli.Optional(cli.List(cli.Choice(*SUITE))), None,
            "a subset of the suite, run in this order; null: all of it"),
    cli.Key("skip", cli.List(cli.Choice(*SUITE)), (), "scripts to leave out"),
    cli.Key("cache_dir", cli.Path(), str(DEFAULT_CACHE),
            "persistent XLA compilation cache shared by the scripts and kept between runs"),
    cli.Key("cold", cli.Bool(), False, "empty the cache first: every program compiles cold"),
    cli.Key("cache", cli.Bool(), True, "false: no shared persistent compilation cache"),
    cli.Key("timeout_min", cli.Float(gt=0), 30.0, "minutes per script before it is killed"),
    cli.Key("progress", cli.Bool(), True, "a progress bar (scripts done, the running one's newest log line)"),
    cli.Key("dry_run", cli.Bool(), False, "print each script's command line (and the result folder), run nothing"),
    examples=("python -m benchmarks.run_all", "python -m benchmarks.run_all quick=true",
              "python -m benchmarks.run_all only=stages,roofline results=/tmp/r cold=true",
              "python -m benchmarks.run_all quick=true dry_run=true"),
)


def child_command(name: str, quick: bool) -> list[str]:
    """The command line that runs script ``name`` of SUITE (``sys.executable -m benchmarks.MODULE key=value ...``)."""
    module, full, small, _ = SUITE[name]
    return [sys.executable, "-m", f"benchmarks.{module}", *(small if quick else full)]


def machine_line(env) -> str:
    """common.machine() from a child, so this process never initialises a backend (on a GPU it would hold the
    device's memory while the benchmarks run)."""
    code = "from benchmarks.common import machine; print(machine())"
    try:
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300,
                              cwd=ROOT)
        return proc.stdout.strip().splitlines()[-1]
    except Exception as e:  # noqa: BLE001
        return f"unknown ({e})"


def _items(value) -> list[str]:
    """A list key of a script's JSON ``args`` as texts: a JSON list (``envs=1,8``), or the comma-separated text that
    result files written before the ``key=value`` command lines hold."""
    return value.split(",") if isinstance(value, str) else [str(v) for v in value]


def headline(results: Path) -> list[str]:
    """A few figures from the scripts' JSON: the README's summary table."""
    lines = []
    stages = results / "stages.json"
    if stages.exists():
        data = json.loads(stages.read_text())
        rows = data["results"]
        envs = _items(data["args"]["envs"])
        names = [s for s in _items(data["args"]["stages"]) if any(k.startswith(s + " @") for k in rows)]
        lines += ["| stage | " + " | ".join(f"{n} envs" for n in envs)
                  + " | x Craftax-Pixels @ 64 | first call s @ 64 |",
                  "|---|" + "---|" * (len(envs) + 2)]
        for s in names:
            cells = [f"{rows[f'{s} @ {n} envs']['rate']:,.0f}" if f"{s} @ {n} envs" in rows else "-" for n in envs]
            r64 = rows.get(f"{s} @ 64 envs")
            xp = f"{r64['x_pixels']:.2f}" if r64 and r64.get("x_pixels") else "-"
            fc = f"{r64['first_call_s']:.0f}" if r64 else "-"
            lines.append(f"| {s} | " + " | ".join(cells) + f" | {xp} | {fc} |")
        for c in ("Craftax-Classic-Symbolic", "Craftax-Classic-Pixels"):
            if c in rows:
                lines.append(f"| {c} (random policy, 64 envs) | " + " | ".join("-" for _ in envs) +
                             f" | {rows[c]['x_pixels']:.2f} | {rows[c]['first_call_s']:.0f} |")
        # the Craftax pixel PPO trainer: its rate in its env count's column, beside stage (e)'s
        ppo = {k.split(" @ ")[1].split()[0]: v for k, v in rows.items()
               if k.startswith("Craftax-Classic-Pixels PPO @ ")}
        if ppo:
            first = ppo.get("64") or next(iter(ppo.values()))
            xp = f"{first['x_pixels']:.2f}" if first.get("x_pixels") else "-"
            lines.append("| Craftax-Classic-Pixels PPO trainer (PureJaxRL shape) | " + " | ".join(
                f"{ppo[n]['rate']:,.0f}" if n in ppo else "-" for n in envs) + f" | {xp} | "
                f"{first['first_call_s']:.0f} |")
        for n, v in (data.get("trainer_against_trainer") or {}).items():
            lines += ["", f"Trainer against trainer at {n} envs: copl_jax's training program {v['copl_jax']:,.0f} "
                      f"env steps/s, the Craftax-Classic-Pixels PPO trainer {v['craftax_ppo']:,.0f}: "
                      f"**{v['ratio']:.2f}x**."]
        if data.get("skipped"):
            lines += ["", "Not built (the trainer's programs did not import): " + ", ".join(data["skipped"])]
    roof = results / "roofline.json"
    if roof.exists():
        data = json.loads(roof.read_text())
        g = next(iter(data["grounding"].values()))
        # the trainer runs the forward in chunks (at most copl_jax.train.rollout.GROUNDING_CHUNK): those rows too
        chunked = [(k.rsplit("chunks of ", 1)[1], v) for k, v in data["grounding"].items() if "chunks of" in k]
        chunk_text = "".join(f"; in chunks of {c} frames {v['wall_rate']:,.0f} frames/s = **{v['fraction_of_peak']:.0%}**"
                             for c, v in chunked)
        trainer = f"the trainer's chunks: at most {data['trainer_chunk']} frames; " if data.get("trainer_chunk") else ""
        lines += ["", f"Roofline: fp32 matmul peak {data['peak_fp32_flops'] / 1e9:,.0f} GFLOP/s; grounding forward "
                  f"{g['flops_per_frame'] / 1e6:,.0f} MFLOP/frame, as one 64-frame batch {g['wall_rate']:,.0f} "
                  f"frames/s = **{g['fraction_of_peak']:.0%} of peak**{chunk_text} ({trainer}goal >= 35%)."]
        flops = data.get("train_flops_per_env_step") or {}
        if flops and all(flops.values()):
            lines += ["", f"Training program: {sum(flops.values()) / 1e6:,.0f} MFLOP per env step ("
                      + ", ".join(f"{k} {v / 1e6:,.1f}" for k, v in flops.items()) + ")."]
    startup = results / "startup.json"
    if startup.exists():
        rows = json.loads(startup.read_text())["rows"]
        lines += ["", "Command to first update: " + "; ".join(
            f"{mode} {statistics.median(r['marks']['first_update'] for r in rs):.0f} s" for mode, rs in rows.items())
            + " (goal <= 60 s)."]
    return lines


def last_line(path: Path, width: int = 60) -> str:
    """The log's newest non-empty line (tqdm's carriage returns split), cut to ``width``: the bar's postfix."""
    try:
        tail = path.read_bytes()[-2000:].decode(errors="replace")
    except OSError:
        return ""
    lines = [ln.strip() for ln in tail.replace("\r", "\n").splitlines() if ln.strip()]
    return lines[-1][:width] if lines else ""


def run_child(cmd, log, log_path: Path, env, timeout_s: float, bar) -> int | str:
    """Run one script with its output in ``log``; while it runs, the bar shows its newest log line."""
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
    t0 = time.perf_counter()
    while True:
        try:
            return proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            if time.perf_counter() - t0 > timeout_s:
                proc.kill()
                proc.wait()
                return "timeout"
            bar.set_postfix_str(last_line(log_path))


def main(argv=None):
    args = COMMAND.parse(argv)
    results = Path(args.results or ("/tmp/copl_bench_quick" if args.quick else HERE / "results")).resolve()
    names = list(args.only) if args.only else list(SUITE)
    names = [n for n in names if n not in args.skip]
    if args.dry_run:
        cache_plan = ("no compilation cache" if not args.cache else "a fresh temporary XLA cache" if args.quick else
                      f"the XLA cache {Path(args.cache_dir)}" + (", emptied first" if args.cold else ""))
        print(f"results in {results}; {cache_plan}")
        for name in names:
            print(f"== {name}: {shlex.join(['python', *child_command(name, args.quick)[1:]])}")
        return
    (results / "logs").mkdir(parents=True, exist_ok=True)

    env = dict(os.environ, COPL_BENCH_RESULTS=str(results), PYTHONUNBUFFERED="1")
    env.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    cache_state = "no compilation cache"
    if args.cache:
        cache = Path(tempfile.mkdtemp(prefix="copl_bench_xla_quick_") if args.quick else args.cache_dir)
        if args.cold:
            shutil.rmtree(cache, ignore_errors=True)
        cache.mkdir(parents=True, exist_ok=True)
        entries = sum(1 for _ in cache.iterdir())
        cache_state = (f"XLA cache warm ({entries} entries in {cache} at the start)" if entries else
                       f"XLA cache cold (empty {cache} at the start)")
        env.update(JAX_COMPILATION_CACHE_DIR=str(cache), JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="1",
                   JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
    started = datetime.datetime.now(datetime.timezone.utc)
    t_all = time.perf_counter()
    machine = machine_line(env)
    print(f"Machine: {machine}", flush=True)
    status = {}
    print(cache_state, flush=True)
    bar = tqdm(total=len(names), unit="script", disable=not args.progress, dynamic_ncols=True)
    try:
        for name in names:
            cmd = child_command(name, args.quick)
            bar.write(f"== {name}: {' '.join(cmd[1:])}")
            bar.set_description(name)
            t0 = time.perf_counter()
            log_path = results / "logs" / f"{name}.log"
            with open(log_path, "w") as log:
                rc = run_child(cmd, log, log_path, env, args.timeout_min * 60, bar)
            status[name] = (rc, time.perf_counter() - t0, " ".join(["python", *cmd[1:]]))
            bar.write(f"   {'ok' if rc == 0 else f'FAILED ({rc})'} in {status[name][1]:.0f} s (log: {log_path})")
            bar.update(1)
    finally:
        bar.close()
        if args.quick and args.cache:
            shutil.rmtree(cache, ignore_errors=True)
    total = time.perf_counter() - t_all

    lines = ["# Benchmark summary", "", f"Machine: {machine}.", "",
             f"`python -m benchmarks.run_all{' quick=true' if args.quick else ''}` started "
             f"{started:%Y-%m-%d %H:%M} UTC, took {total / 60:.1f} min (goal: under 15 min on the 2-core machine); "
             f"{cache_state}.", ""]
    lines += headline(results)
    lines += ["", "| script | status | seconds | command |", "|---|---|---|---|"]
    for name, (rc, secs, cmd) in status.items():
        lines.append(f"| {name} | {'ok' if rc == 0 else f'failed ({rc})'} | {secs:.0f} | `{cmd}` |")
    for name in status:
        md = results / f"{SUITE[name][3]}.md"
        lines += ["", "---", "", f"## {SUITE[name][0]}", ""]
        if status[name][0] == 0 and md.exists():
            body = md.read_text().strip().splitlines()
            # the scripts' own "# Title" becomes a sub-heading here
            lines += [("#" + ln) if ln.startswith("#") else ln for ln in body]
        else:
            log = (results / "logs" / f"{name}.log").read_text().strip().splitlines()
            lines += ["Failed; last lines of its log:", "", "```", *log[-15:], "```"]
    (results / "summary.md").write_text("\n".join(lines) + "\n")
    print(f"\nWrote {results / 'summary.md'} ({total / 60:.1f} min)")
    sys.exit(0 if all(rc == 0 for rc, _, _ in status.values()) else 1)


if __name__ == "__main__":
    main()
