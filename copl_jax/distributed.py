"""Several hosts, one training run: ``jax.distributed.initialize`` from environment variables.

This module imports nothing of copl_jax but the command-line helpers, because ``jax.distributed.initialize`` must
run before anything touches a JAX device, and importing the world (``copl_jax.world``, hence ``copl_jax.train``)
already puts its tables on one. ``python -m copl_jax.train`` calls ``initialize_distributed()`` first thing.
"""

from __future__ import annotations

import os

from copl_jax import cli

VARIABLES = ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID")
AUTO_VARIABLE = "COPL_JAX_DISTRIBUTED"


def initialize_distributed(environ: dict[str, str] | None = None) -> bool:
    """``jax.distributed.initialize`` as the environment asks, before any other JAX call; False when it does not.

    ``JAX_COORDINATOR_ADDRESS=host:port JAX_NUM_PROCESSES=P JAX_PROCESS_ID=i``: process i of P (every host gives
    the same address and count and its own id; the coordinator runs in process 0, on the address's host).
    ``COPL_JAX_DISTRIBUTED=auto``: JAX's own cluster detection (SLURM, Open MPI, ...) picks all three. Bad values
    are refused (``cli.UsageError``, one line) before JAX sees them."""
    env = os.environ if environ is None else environ
    if env.get(AUTO_VARIABLE, "").lower() == "auto":
        import jax

        jax.distributed.initialize()
        return True
    if not env.get(VARIABLES[0]):
        return False
    missing = [v for v in VARIABLES if not env.get(v)]
    if missing:
        raise cli.UsageError(f"{VARIABLES[0]} is set but {', '.join(missing)} not; accepted: all of "
                             f"{', '.join(VARIABLES)}, or {AUTO_VARIABLE}=auto on a cluster JAX detects")
    numbers = {}
    for name in VARIABLES[1:]:
        try:
            numbers[name] = int(env[name])
        except ValueError:
            raise cli.UsageError(f"{name}={env[name]!r}; accepted: an int") from None
    count, pid = numbers["JAX_NUM_PROCESSES"], numbers["JAX_PROCESS_ID"]
    if count < 1 or not 0 <= pid < count:
        raise cli.UsageError(f"JAX_NUM_PROCESSES={count}, JAX_PROCESS_ID={pid}; accepted: JAX_NUM_PROCESSES >= 1 "
                             f"and 0 <= JAX_PROCESS_ID < JAX_NUM_PROCESSES")
    import jax

    jax.distributed.initialize(env[VARIABLES[0]], num_processes=count, process_id=pid)
    return True
