"""Suite-wide XLA settings: cheaper compiles, and one compilation cache shared by every test, worker and child.

The suite compiles a few hundred small programs and runs each for a moment, so compiling is most of its time.
LLVM's optimisation passes are most of a compile and buy nothing at these sizes; tests/test_golden.py's numbers,
recorded at XLA's default level, hold at this one to its tolerance. Many tests build the same program (a world's
step, the tiny trainer) from their own closures: the persistent cache turns each repeat into a load from disk.
``COPL_TEST_XLA_DEFAULTS=1`` runs the suite at XLA's defaults instead.
"""

from __future__ import annotations

import os
import shutil
import tempfile

CHEAP_COMPILES = "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
_CACHE_ENV = "COPL_JAX_CACHE"  # copl_jax.train's command line reads it too, so child processes share the cache
_OWNED = "_COPL_TEST_CACHE_OWNER"

if os.environ.get("COPL_TEST_XLA_DEFAULTS") != "1":
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_backend_optimization_level" not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} {CHEAP_COMPILES}".strip()
    if _CACHE_ENV not in os.environ:  # the first process (pytest, or xdist's controller) makes it; workers inherit
        os.environ[_CACHE_ENV] = tempfile.mkdtemp(prefix="copl_jax_test_xla_")
        os.environ[_OWNED] = str(os.getpid())

    import jax

    jax.config.update("jax_compilation_cache_dir", os.environ[_CACHE_ENV])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def pytest_unconfigure(config):
    if os.environ.get(_OWNED) == str(os.getpid()):
        shutil.rmtree(os.environ[_CACHE_ENV], ignore_errors=True)
