"""One training run over many devices: the seeds and environments of the ``RunnerState`` split over a device mesh.

``devices=N`` (or ``all``) lays the chosen devices out as a 2-D ``Mesh`` with axes ``("seeds", "envs")``: as many
devices along ``seeds`` as divide both N and the run's seed count, the rest along ``envs``. Every per-seed leaf
(agent and optimiser state, novelty state, key, update count) is split over ``seeds`` and copied along ``envs``;
every leaf of the env carry (``RunnerState.env``, [S, B, ...]) is split over both. The unchanged training program
is then jitted with those shardings: XLA's SPMD partitioner runs each device's share of the rollout and computes the
same global PPO loss, whose gradient it all-reduces across the ``envs`` devices -- the cross-device gradient
average -- so a sharded run computes what the one-device run of the same total envs does, up to the order of float
sums. Minibatch permutations, GAE and the metrics are global ops and stay so.

Several hosts: each runs the same command with ``JAX_COORDINATOR_ADDRESS``, ``JAX_NUM_PROCESSES`` and
``JAX_PROCESS_ID`` set, or ``COPL_JAX_DISTRIBUTED=auto`` on a cluster JAX detects (SLURM, Open MPI, ...), and
``copl_jax.distributed.initialize_distributed`` joins them before anything else; ``devices=all`` then means every
device of every host (docs/ecosystem.md, "Many devices").
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from copl_jax import cli

AXES = ("seeds", "envs")


class ShardingError(cli.UsageError):
    """A ``devices`` setting this machine or this run cannot honour; one line naming the value and what fits."""


def device_count(devices: int | str) -> int:
    """The number of devices ``devices`` (an int or ``"all"``) names on this machine (all hosts' devices)."""
    available = jax.device_count()
    if devices == "all":
        return available
    if isinstance(devices, bool) or not isinstance(devices, int) or devices < 1:
        raise ShardingError(f"devices={devices!r}; accepted: an int >= 1 or all")
    if devices > available:
        raise ShardingError(f"devices={devices}: only {available} {jax.default_backend()} device(s) here; accepted: "
                            f"1 to {available}, or all")
    return devices


def mesh_shape(devices: int, seeds: int, num_envs: int) -> tuple[int, int]:
    """(devices along seeds, devices along envs): seeds take the largest share that divides both, envs the rest,
    which must divide ``num_envs``."""
    along_seeds = math.gcd(devices, seeds)
    along_envs = devices // along_seeds
    if num_envs % along_envs:
        fits = [n for n in range(1, devices) if num_envs % (n // math.gcd(n, seeds)) == 0]
        raise ShardingError(f"devices={devices} would split num_envs={num_envs} over {along_envs} devices (seeds="
                            f"{seeds} over {along_seeds}), which does not divide it; accepted: num_envs a multiple of "
                            f"{along_envs}, or devices one of {', '.join(map(str, fits))}")
    return along_seeds, along_envs


def make_mesh(devices: int | str, seeds: int, num_envs: int) -> Mesh:
    """The ("seeds", "envs") mesh over the first ``devices`` devices (``jax.devices()``'s order: all of one host's
    before the next host's, so the ``envs`` neighbours sit on one host where they can)."""
    n = device_count(devices)
    shape = mesh_shape(n, seeds, num_envs)
    return Mesh(np.asarray(jax.devices()[:n]).reshape(shape), AXES)


@dataclasses.dataclass(frozen=True)
class Layout:
    """Where the leaves of a ``RunnerState`` live on a mesh."""

    mesh: Mesh

    @property
    def per_seed(self) -> NamedSharding:  # [S, ...]: agent, optimiser, novelty, key, update
        return NamedSharding(self.mesh, PartitionSpec("seeds"))

    @property
    def per_env(self) -> NamedSharding:  # [S, B, ...]: the env carry
        return NamedSharding(self.mesh, PartitionSpec("seeds", "envs"))

    @property
    def replicated(self) -> NamedSharding:  # seed keys in, metrics out
        return NamedSharding(self.mesh, PartitionSpec())

    def runner(self, state_cls) -> Any:
        """A ``state_cls`` (RunnerState) whose fields are shardings: a pytree prefix of the runner, which ``jit``
        broadcasts over each field's leaves. Only the ``env`` field carries an env axis."""
        return state_cls(**{f.name: self.per_env if f.name == "env" else self.per_seed
                            for f in dataclasses.fields(state_cls)})


def jit_programs(chunk_fn: Callable, init_fn: Callable, layout: Layout, state_cls, init_compiler_options=None):
    """``chunk_fn`` (runner -> (runner, metrics), the input donated) and ``init_fn`` (seed keys -> runner) jitted
    for ``layout``: the runner in its split layout on both sides, seed keys and metrics copied on every device
    (so every host reads the metrics and the same keys start every shard)."""
    runner = layout.runner(state_cls)
    chunk = jax.jit(chunk_fn, in_shardings=(runner,), out_shardings=(runner, layout.replicated), donate_argnums=0)
    init = jax.jit(init_fn, in_shardings=(layout.replicated,), out_shardings=runner,
                   compiler_options=init_compiler_options)
    return chunk, init


def update_count(runner) -> int:
    """The updates done, read from this process's first shard (every seed has done the same number; with seeds
    split over hosts no process holds them all)."""
    return int(np.asarray(runner.update.addressable_data(0)).ravel()[0])


def describe(mesh: Mesh) -> str:
    """'2 cpu devices (1 along seeds x 2 along envs), 1 process' for the run's first lines."""
    n = mesh.devices.size
    return (f"{n} {mesh.devices.flat[0].platform} device{'s' * (n > 1)} ({mesh.shape['seeds']} along seeds x "
            f"{mesh.shape['envs']} along envs), {jax.process_count()} process{'es' * (jax.process_count() > 1)}")
