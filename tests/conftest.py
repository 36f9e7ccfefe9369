"""Suite-wide settings: one XLA compilation cache shared by every test, worker and child, the files dearest first,
and a compile profile at the end of the log.

The suite compiles a few hundred small programs and runs each for a moment, so compiling is most of its time.
Many tests build the same program (a world's step, the tiny trainer) from their own closures: the persistent cache
turns each repeat into a load from disk. XLA's cheapest compile level (``--xla_backend_optimization_level=0``) is
not used: it makes the tiny grounding pretraining diverge to NaN within four steps
(test_training_reduces_loss_and_resume_is_exact), so the suite would test other numerics than the runs use.
``COPL_TEST_XLA_DEFAULTS=1`` turns the shared cache (and the profile) off.

The profile lists the programs compiled (cache misses) by test, dearest first, and the cache's loads, so each CI
log says which tests' programs cost the suite its time.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import threading
from collections import defaultdict
from pathlib import Path

# Test files by their cost, dearest first; the rest follow as collected. ``--dist loadfile`` gives a worker the next
# file when it runs dry, so the long files go first and no long file is left to the end while the other worker idles.
_DEAREST_FIRST = ("test_train.py", "test_grounding_pretrain.py", "test_sharding.py", "test_golden.py", "test_world.py",
                  "test_render_episode.py", "test_render.py", "test_grounding_model.py")

_CACHE_ENV = "COPL_JAX_CACHE"  # copl_jax.train's command line reads it too, so child processes share the cache
_OWNED = "_COPL_TEST_CACHE_OWNER"
_PROFILE_TOP = 25  # tests and programs listed in the summary

_SHARED_CACHE = os.environ.get("COPL_TEST_XLA_DEFAULTS") != "1"
_compiles: list[tuple[str, str, float, bool]] = []  # (test id, program, seconds, loaded from the cache)
_test = {"id": "(collection)"}
_hit = threading.local()  # a cache hit is reported just before its compile's duration, on the same thread

if _SHARED_CACHE:
    if _CACHE_ENV not in os.environ:  # the first process (pytest, or xdist's controller) makes it; workers inherit
        os.environ[_CACHE_ENV] = tempfile.mkdtemp(prefix="copl_jax_test_xla_")
        os.environ[_OWNED] = str(os.getpid())

    import jax
    from jax import monitoring

    jax.config.update("jax_compilation_cache_dir", os.environ[_CACHE_ENV])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)

    def _on_event(event: str, **kwargs) -> None:
        if event == "/jax/compilation_cache/cache_hits":
            _hit.value = True

    def _on_duration(event: str, seconds: float, **kwargs) -> None:
        if event == "/jax/core/compile/backend_compile_duration":
            _compiles.append((_test["id"], str(kwargs.get("fun_name", "?")), seconds, getattr(_hit, "value", False)))
            _hit.value = False

    monitoring.register_event_listener(_on_event)
    monitoring.register_event_duration_secs_listener(_on_duration)


def _profile_dir() -> Path:
    return Path(os.environ[_CACHE_ENV] + "_compiles")


def pytest_configure(config):
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False  # xdist would otherwise order the files by their number of tests


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(_DEAREST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each file's tests stay in order


def pytest_runtest_logstart(nodeid, location):
    _test["id"] = nodeid


def pytest_sessionfinish(session):
    if _SHARED_CACHE and _compiles:  # each process (worker or not) leaves its own file for the summary
        _profile_dir().mkdir(exist_ok=True)
        lines = [f"{seconds:.3f}\t{int(hit)}\t{test}\t{name}" for test, name, seconds, hit in _compiles]
        (_profile_dir() / f"{os.getpid()}.tsv").write_text("\n".join(lines) + "\n")


def pytest_terminal_summary(terminalreporter):
    if not _SHARED_CACHE or not _profile_dir().is_dir():
        return
    rows = [line.split("\t") for f in sorted(_profile_dir().glob("*.tsv")) for line in f.read_text().splitlines()]
    misses = sorted(((float(s), t, n) for s, hit, t, n in rows if hit == "0"), reverse=True)
    hits = [float(s) for s, hit, _, _ in rows if hit == "1"]
    by_test = defaultdict(float)
    for seconds, test, _ in misses:
        by_test[test] += seconds
    write = terminalreporter.write_line
    terminalreporter.section("XLA compiles")
    write(f"{len(misses)} programs compiled in {sum(s for s, _, _ in misses):.0f} s; {len(hits)} loaded from the "
          f"cache in {sum(hits):.0f} s")
    write(f"dearest tests by compile seconds (top {_PROFILE_TOP}):")
    for test, seconds in sorted(by_test.items(), key=lambda kv: -kv[1])[:_PROFILE_TOP]:
        write(f"{seconds:8.1f}s  {test}")
    by_name = defaultdict(list)
    for seconds, test, name in misses:
        by_name[name].append((seconds, test))
    write(f"dearest programs, compiled how often and by how many tests (top {_PROFILE_TOP}):")
    for name, runs in sorted(by_name.items(), key=lambda kv: -sum(s for s, _ in kv[1]))[:_PROFILE_TOP]:
        write(f"{sum(s for s, _ in runs):8.1f}s  {name} x{len(runs)} in {len({t for _, t in runs})} test(s), "
              f"dearest {max(runs)[1]}")


def pytest_unconfigure(config):
    if os.environ.get(_OWNED) == str(os.getpid()):
        shutil.rmtree(os.environ[_CACHE_ENV], ignore_errors=True)
        shutil.rmtree(_profile_dir(), ignore_errors=True)
