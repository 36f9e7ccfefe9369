"""Suite-wide XLA settings: one compilation cache shared by every test, worker and child.

The suite compiles a few hundred small programs and runs each for a moment, so compiling is most of its time.
Many tests build the same program (a world's step, the tiny trainer) from their own closures: the persistent cache
turns each repeat into a load from disk. XLA's cheapest compile level (``--xla_backend_optimization_level=0``) is
not used: it makes the tiny grounding pretraining diverge to NaN within four steps
(test_training_reduces_loss_and_resume_is_exact), so the suite would test other numerics than the runs use.
``COPL_TEST_XLA_DEFAULTS=1`` turns the shared cache off as well.
"""

from __future__ import annotations

import os
import shutil
import tempfile

_CACHE_ENV = "COPL_JAX_CACHE"  # copl_jax.train's command line reads it too, so child processes share the cache
_OWNED = "_COPL_TEST_CACHE_OWNER"

if os.environ.get("COPL_TEST_XLA_DEFAULTS") != "1":
    if _CACHE_ENV not in os.environ:  # the first process (pytest, or xdist's controller) makes it; workers inherit
        os.environ[_CACHE_ENV] = tempfile.mkdtemp(prefix="copl_jax_test_xla_")
        os.environ[_OWNED] = str(os.getpid())

    import jax

    jax.config.update("jax_compilation_cache_dir", os.environ[_CACHE_ENV])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def pytest_unconfigure(config):
    if os.environ.get(_OWNED) == str(os.getpid()):
        shutil.rmtree(os.environ[_CACHE_ENV], ignore_errors=True)
