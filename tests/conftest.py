"""Suite-wide settings: one XLA compilation cache shared by every test, worker and child, and the files dearest first.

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

# Test files by their cost, dearest first; the rest follow as collected. ``--dist loadfile`` gives a worker the next
# file when it runs dry, so the long files go first and no long file is left to the end while the other worker idles.
_DEAREST_FIRST = ("test_train.py", "test_grounding_pretrain.py", "test_sharding.py", "test_golden.py", "test_world.py",
                  "test_render_episode.py", "test_render.py", "test_grounding_model.py")

_CACHE_ENV = "COPL_JAX_CACHE"  # copl_jax.train's command line reads it too, so child processes share the cache
_OWNED = "_COPL_TEST_CACHE_OWNER"

if os.environ.get("COPL_TEST_XLA_DEFAULTS") != "1":
    if _CACHE_ENV not in os.environ:  # the first process (pytest, or xdist's controller) makes it; workers inherit
        os.environ[_CACHE_ENV] = tempfile.mkdtemp(prefix="copl_jax_test_xla_")
        os.environ[_OWNED] = str(os.getpid())

    import jax

    jax.config.update("jax_compilation_cache_dir", os.environ[_CACHE_ENV])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def pytest_configure(config):
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False  # xdist would otherwise order the files by their number of tests


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(_DEAREST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each file's tests stay in order


def pytest_unconfigure(config):
    if os.environ.get(_OWNED) == str(os.getpid()):
        shutil.rmtree(os.environ[_CACHE_ENV], ignore_errors=True)
