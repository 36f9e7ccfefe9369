"""Shared timing helpers for the benchmarks: jitted random-policy scans, medians, result files."""

from __future__ import annotations

import concurrent.futures
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import jax
import jax.numpy as jnp

from copl_jax import cli

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent  # the repository root: ``python -m benchmarks.NAME`` runs from here
# Where result files go (the suite's, and the probes' beside the probes); run_all.py (or you) can point
# COPL_BENCH_RESULTS elsewhere, e.g. for a smoke run that must not overwrite the committed figures.
RESULTS = Path(os.environ.get("COPL_BENCH_RESULTS", HERE / "results"))
PROBE_RESULTS = Path(os.environ.get("COPL_BENCH_RESULTS", HERE / "probes" / "results"))


def machine() -> str:
    """One line naming the machine the figures came from, with the CPU model (the same VM has run on different
    CPUs: figures taken on two CPU models do not compare)."""
    dev = jax.devices()[0]
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:  # not Linux: platform's name will do
        pass
    return f"{cpu}, {os.cpu_count()} cores, jax {jax.__version__} on {dev.platform}"


def _checksum(obs) -> jax.Array:
    """A scalar that depends on every observation leaf, so XLA cannot drop the work that made them."""
    return sum(jnp.sum(leaf.astype(jnp.float32)) for leaf in jax.tree.leaves(obs))


def random_rollout(env, params, num_envs: int, num_steps: int, action_sampler, consume_obs: bool = False):
    """A jitted function (key) -> scalar that runs ``num_steps`` auto-resetting steps of ``num_envs`` envs.

    With ``consume_obs`` every observation feeds the result (pixels must be rendered, as a policy would need)."""

    def run(key):
        keys = jax.random.split(key, num_envs)
        _, state = jax.vmap(env.reset, in_axes=(0, None))(keys, params)

        def body(state, k):
            k_act, k_step = jax.random.split(k)
            actions = action_sampler(jax.random.split(k_act, num_envs))
            obs, state, reward, *_ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(
                jax.random.split(k_step, num_envs), state, actions, params)
            return state, reward.sum() + (_checksum(obs) if consume_obs else 0.0)

        state, rewards = jax.lax.scan(body, state, jax.random.split(key, num_steps))
        return rewards.sum()

    return jax.jit(run)


def interleaved_rates(fns: dict, num_envs: dict | int, num_steps: int, repeats: int = 3) -> dict:
    """Compile every rollout in ``fns``, then time them in turn ``repeats`` times (A B A B ...), so that a busy
    machine slows all of them alike. Returns per label: median env steps/s, every run, first-call seconds."""
    envs = num_envs if isinstance(num_envs, dict) else {label: num_envs for label in fns}
    out = {}
    for label, fn in fns.items():
        t0 = time.perf_counter()
        jax.block_until_ready(fn(jax.random.PRNGKey(0)))
        out[label] = {"first_call_s": time.perf_counter() - t0, "runs": []}
    for r in range(repeats):
        for label, fn in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(jax.random.PRNGKey(r + 1)))
            out[label]["runs"].append(envs[label] * num_steps / (time.perf_counter() - t0))
    for label in fns:
        out[label]["steps_per_s"] = statistics.median(out[label]["runs"])
    return out


def write_results(name: str, payload: dict, markdown: str, folder: Path | None = None) -> None:
    """``name``.json and ``name``.md in ``folder`` (default RESULTS; the probes pass PROBE_RESULTS)."""
    folder = RESULTS if folder is None else folder
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.json").write_text(json.dumps(payload, indent=2))
    (folder / f"{name}.md").write_text(markdown)


def round_steps(num_envs: int, num_steps: int, chunk_length: int = 10, minibatches: int = 4) -> int:
    """The shortest rollout of at least ``num_steps`` steps that the trainer's default PPO config accepts (a
    multiple of its chunk length whose chunks split into its minibatches): stage (e) runs ``num_envs`` x this env
    steps a call, and the Craftax PPO stage beside it the same."""
    steps = max(chunk_length, -(-num_steps // chunk_length) * chunk_length)
    while (num_envs * steps // chunk_length) % minibatches:
        steps += chunk_length
    return steps


def uniform_multidiscrete(dims):
    """Action sampler for MultiDiscrete ``dims``: keys[B] -> int32[B, len(dims)]."""

    def sample(keys):
        def one(k):
            ks = jax.random.split(k, len(dims))
            return jnp.stack([jax.random.randint(ks[i], (), 0, d) for i, d in enumerate(dims)])

        return jax.vmap(one)(keys)

    return sample


# ------------------------------------------------------------------------------------------------------------------
# Ahead-of-time compiled timing, XLA's cost and memory analyses, peak memory. Used by bench_stages, bench_roofline
# and bench_scaling; device-agnostic (CPU or GPU).

_CACHE_HITS = threading.local()  # per thread: interleaved_compiled may compile several programs at once


def _cache_hits() -> int:
    return getattr(_CACHE_HITS, "n", 0)


def _count_cache_hits(name, **_):
    if name == "/jax/compilation_cache/cache_hits":
        _CACHE_HITS.n = _cache_hits() + 1


try:  # run_all.py may switch on jax's persistent compilation cache; say where a compile time is a cache hit
    jax.monitoring.register_event_listener(_count_cache_hits)
except Exception:  # noqa: BLE001 - the figures just lose their cache marker
    pass


def compile_timed(fn, *args):
    """AOT-compile the jitted ``fn`` for ``args``: (compiled, {"lower_s": trace + lower, "compile_s": XLA,
    "cache_hit": whether XLA's compile came from jax's persistent compilation cache}).

    Calling ``compiled(*args)`` afterwards runs exactly that executable (no second trace or compile)."""
    t0 = time.perf_counter()
    lowered = fn.lower(*args)
    compiled, times = _compile_lowered(lowered)
    return compiled, dict(times, lower_s=time.perf_counter() - t0 - times["compile_s"])


def _compile_lowered(lowered):
    """XLA-compile a lowered program: (compiled, {"compile_s", "cache_hit"}). Safe to call from worker threads:
    XLA compiles without the GIL, and cache hits are counted per thread."""
    hits = _cache_hits()
    t0 = time.perf_counter()
    compiled = lowered.compile()
    return compiled, {"compile_s": time.perf_counter() - t0, "cache_hit": _cache_hits() > hits}


def compile_note(r: dict) -> str:
    """'lower + compile' seconds for a table cell, marked where the compile was a persistent-cache hit."""
    return f"{r['lower_s']:.1f} + {r['compile_s']:.1f}" + (" (cached)" if r.get("cache_hit") else "")


def xla_flops(compiled) -> float | None:
    """FLOPs of one call of ``compiled`` by XLA's cost analysis (None where the backend gives none).

    Caveat: XLA's HloCostAnalysis counts a while loop's body once (``lax.scan`` included), not once per iteration."""
    try:
        cost = compiled.cost_analysis()
    except Exception:  # noqa: BLE001 - some backends raise instead of returning nothing
        return None
    if isinstance(cost, (list, tuple)):  # older jax: one dict per device/partition
        cost = cost[0] if cost else None
    if not cost or "flops" not in cost:
        return None
    return float(cost["flops"])


def xla_memory(compiled) -> dict | None:
    """Bytes by XLA's buffer assignment for one call of ``compiled``: arguments, outputs, temporaries, generated
    code, and ``total`` (their sum less aliased buffers; or XLA's own ``peak_memory_in_bytes`` where it is larger).

    This is what the executable needs on its device beyond constants folded into it; it leaves out the process's
    own footprint (the Python runtime, jax, other live arrays). None where the backend gives no analysis."""
    try:
        m = compiled.memory_analysis()
    except Exception:  # noqa: BLE001
        return None
    if m is None:
        return None
    out = {k: int(getattr(m, f"{k}_size_in_bytes", 0) or 0)
           for k in ("argument", "output", "alias", "temp", "generated_code")}
    out["total"] = out["argument"] + out["output"] - out["alias"] + out["temp"] + out["generated_code"]
    peak = int(getattr(m, "peak_memory_in_bytes", 0) or 0)
    out["peak_reported"] = peak
    out["total"] = max(out["total"], peak)
    return out


def max_rss_bytes() -> int:
    """Peak resident set size of this process so far (Linux reports KiB, macOS bytes)."""
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(rss if sys.platform == "darwin" else rss * 1024)


def device_peak_bytes() -> int | None:
    """Peak bytes in use on the default device since the process started (GPU/TPU allocators; None on CPU)."""
    try:
        stats = jax.devices()[0].memory_stats()
    except Exception:  # noqa: BLE001
        return None
    if not stats:
        return None
    return int(stats.get("peak_bytes_in_use", stats.get("bytes_in_use", 0)))


def memory_in_subprocess(module: str, label: str, extra_args: list[str], timeout: float = 900.0) -> dict:
    """Run ``python -m module measure_one=LABEL extra_args`` (from the repository root) in a fresh Python
    process; it builds and compiles only that configuration, runs it once, and prints one JSON line
    (``print_child_result``). Returns that dict, or ``{"error": ...}``. A fresh process per configuration gives an
    honest peak RSS (and device peak)."""
    cmd = [sys.executable, "-m", module, f"measure_one={label}", *extra_args]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=os.environ.copy(), cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"error": f"timed out after {timeout:.0f} s"}
    for line in reversed(proc.stdout.splitlines()):
        if line.startswith("CHILD_RESULT "):
            return json.loads(line[len("CHILD_RESULT "):])
    return {"error": f"exit {proc.returncode}: {proc.stderr.strip().splitlines()[-1:] or proc.stdout[-200:]}"}


def child_measure(fn, args_fn, rss_before: int) -> dict:
    """In a ``measure_one=`` child: compile ``fn`` for ``args_fn(0)``, run it once, report first-call time and
    peak memory (process RSS, and the device allocator's peak where there is one)."""
    t0 = time.perf_counter()
    compiled, times = compile_timed(fn, *args_fn(0))
    jax.block_until_ready(compiled(*args_fn(0)))
    return dict(times, first_call_s=time.perf_counter() - t0, rss_before_bytes=rss_before,
                max_rss_bytes=max_rss_bytes(), device_peak_bytes=device_peak_bytes(), xla_memory=xla_memory(compiled))


def print_child_result(result: dict) -> None:
    print("CHILD_RESULT " + json.dumps(result), flush=True)


def interleaved_compiled(fns: dict, repeats: int = 3, min_call_s: float = 0.0, compile_workers: int = 1) -> dict:
    """Like ``interleaved_rates`` but ahead-of-time: ``fns`` maps label -> (jitted fn, args_fn, units per call),
    where ``args_fn(i)`` gives the arguments for call ``i`` (e.g. a fresh PRNG key) and "units" are env steps or
    frames. Each fn is traced and lowered (timed), XLA-compiled (timed apart; ``compile_workers`` programs at a
    time in threads, since XLA compiles without the GIL: faster in all, but each program's compile time is then
    measured beside the others) and run once; then all are timed in turn ``repeats`` times (A B C A B C ...) so a
    busy machine slows all of them alike. With ``min_call_s`` a timed measurement repeats the call until it lasts
    about that long (useful on fast accelerators).

    Returns per label: ``rate`` (median units/s), ``runs``, ``lower_s``, ``compile_s``, ``compile_workers``,
    ``first_call_s`` (trace + compile + first run: the wait before the first result; with several workers, the
    compile wait is the program's own), ``calls_per_run``, ``flops``, ``xla_memory``."""
    lowered, lower_s = {}, {}
    for label, (fn, args_fn, units) in fns.items():
        t0 = time.perf_counter()
        lowered[label] = fn.lower(*args_fn(0))
        lower_s[label] = time.perf_counter() - t0
    with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, compile_workers)) as pool:
        futures = {label: pool.submit(_compile_lowered, low) for label, low in lowered.items()}
        compiled_times = {label: f.result() for label, f in futures.items()}
    out, compiled_fns = {}, {}
    for label, (fn, args_fn, units) in fns.items():
        compiled, times = compiled_times[label]
        t1 = time.perf_counter()
        jax.block_until_ready(compiled(*args_fn(0)))
        first_run = time.perf_counter() - t1
        compiled_fns[label] = compiled
        calls = max(1, math.ceil(min_call_s / max(first_run, 1e-6))) if min_call_s else 1
        out[label] = dict(times, lower_s=lower_s[label], compile_workers=compile_workers,
                          first_call_s=lower_s[label] + times["compile_s"] + first_run, first_run_s=first_run,
                          runs=[], calls_per_run=calls, units_per_call=units, flops=xla_flops(compiled),
                          xla_memory=xla_memory(compiled))
    for r in range(repeats):
        for label, (fn, args_fn, units) in fns.items():
            compiled, calls = compiled_fns[label], out[label]["calls_per_run"]
            args = [args_fn(r * calls + c + 1) for c in range(calls)]
            jax.block_until_ready(args)
            t0 = time.perf_counter()
            for a in args:
                res = compiled(*a)
            jax.block_until_ready(res)
            out[label]["runs"].append(units * calls / (time.perf_counter() - t0))
    for label in fns:
        out[label]["rate"] = statistics.median(out[label]["runs"]) if out[label]["runs"] else float("nan")
    return out


def timing_keys(unit: str) -> list:
    """The command-line keys of a timed scan shared by the stage and scaling benchmarks (``unit``: what one median
    is taken over, for the help text)."""
    return [
        cli.Key("env_steps", cli.Int(ge=1), 2048, "env steps per timed call (about)"),
        cli.Key("min_steps", cli.Int(ge=1), 4, "shortest scan per call"),
        cli.Key("max_steps", cli.Int(ge=1), 256, "longest scan per call"),
        cli.Key("repeats", cli.Int(ge=1), 3, f"interleaved timed runs per {unit} (the median is reported)"),
        cli.Key("compile_workers", cli.Int(ge=1), 1,
                "XLA-compile this many programs at a time (threads): a faster suite, but each compile time is then "
                "measured beside the others'"),
        cli.Key("min_call_s", cli.Float(ge=0), 0.0,
                "repeat a call within one timed run until it lasts this long (fast accelerators)"),
        cli.Key("memory", cli.Choice("xla", "rss"), "xla",
                "xla: compiled memory analysis; rss: also a fresh subprocess per configuration"),
    ]


def key_args(i: int):
    """args_fn for rollouts that take one PRNG key."""
    return (jax.random.PRNGKey(i),)


def fmt_bytes(n) -> str:
    if n is None:
        return "n/a"
    for unit, size in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if abs(n) >= size:
            return f"{n / size:,.2f} {unit}" if unit == "GB" else f"{n / size:,.0f} {unit}"
    return f"{n} B"


def memory_cell(row: dict, mode: str) -> str:
    """A result row's memory figure for a Markdown table: peak RSS of its subprocess (and device peak) for
    ``mode == "rss"``, else XLA's memory analysis of the compiled program."""
    if mode == "rss":
        sub = row.get("subprocess", {})
        return sub.get("error") or (fmt_bytes(sub.get("max_rss_bytes")) + (
            f" ({fmt_bytes(sub['device_peak_bytes'])})" if sub.get("device_peak_bytes") else ""))
    return fmt_bytes((row["xla_memory"] or {}).get("total"))


def craftax_rollout(num_envs: int, num_steps: int, name: str = "Craftax-Classic-Symbolic-v1",
                    consume_obs: bool = False):
    """Jitted (key) -> scalar: ``num_steps`` auto-resetting random-policy steps of ``num_envs`` Craftax envs, the
    observations consumed with ``consume_obs`` (the pixel baseline must render, as a policy would need)."""
    from craftax.craftax_env import make_craftax_env_from_name

    env = make_craftax_env_from_name(name, auto_reset=True)
    params = env.default_params
    n_actions = env.action_space(params).n

    def sampler(keys):
        return jax.vmap(lambda k: jax.random.randint(k, (), 0, n_actions))(keys)

    return random_rollout(env, params, num_envs, num_steps, sampler, consume_obs=consume_obs)
