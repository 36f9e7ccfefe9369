"""devices=N: the mesh and its refusals here; in a subprocess with two simulated CPU devices, a tiny run split over
both gives the metrics of the one-device run of the same total envs, through sharded checkpoints and resumes."""

import csv
import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import orbax.checkpoint as ocp
import pytest

from copl_jax import cli
from copl_jax.distributed import initialize_distributed
from copl_jax.train import run_config
from copl_jax.train.config import RunConfig
from copl_jax.train.run import (RESUMABLE_DIFFERENCES, _check_same_run, checkpoint_manager, load_run, restore_runner,
                                train)
from copl_jax.train.sharding import ShardingError, device_count, mesh_shape
from test_train import make_tiny_trainer

TESTS = Path(__file__).resolve().parent


# ---------------------------------------------------------------------------------------------------- the mesh
@pytest.mark.parametrize("devices, seeds, num_envs, shape", [
    (1, 1, 4, (1, 1)),
    (2, 1, 4, (1, 2)),  # one seed: both devices split the envs
    (2, 2, 3, (2, 1)),  # a seed per device: the envs stay whole, so 3 is fine
    (4, 2, 6, (2, 2)),
    (8, 3, 16, (1, 8)),  # no common factor: the seeds are copied, the envs split 8 ways
    (6, 4, 6, (2, 3)),
])
def test_mesh_shape_gives_seeds_the_common_factor_and_envs_the_rest(devices, seeds, num_envs, shape):
    assert mesh_shape(devices, seeds, num_envs) == shape


def test_envs_that_do_not_split_evenly_are_refused():
    with pytest.raises(ShardingError, match=r"devices=3 would split num_envs=4 over 3 devices \(seeds=1 over 1\).*"
                                            r"num_envs a multiple of 3, or devices one of 1, 2$"):
        mesh_shape(3, 1, 4)
    with pytest.raises(cli.UsageError, match="devices=4 would split num_envs=6 over 4"):
        run_config(["devices=4", "num_envs=6"])  # refused with the config, before anything is built
    assert run_config(["devices=2", "num_envs=3", "seeds=2"]).devices == 2


@pytest.mark.parametrize("value, message", [
    ("0", "devices=0; accepted: an int >= 1, or all"),
    ("two", "devices='two'; accepted: an int >= 1, or all"),
    ("1.5", "devices=1.5; accepted: an int >= 1, or all"),
])
def test_bad_device_counts_are_refused(value, message):
    with pytest.raises(cli.UsageError, match=message):
        run_config([f"devices={value}"])


def test_device_count_knows_what_is_here():
    here = jax.device_count()
    assert device_count("all") == here and device_count(1) == 1
    with pytest.raises(ShardingError, match=rf"devices={here + 1}: only {here} cpu device\(s\) here; accepted: 1 to "
                                            rf"{here}, or all"):
        device_count(here + 1)


def test_devices_is_a_resumable_difference_with_an_old_default():
    """Runs saved before the key existed resume (as 1 device), and a run may resume on another device count."""
    assert "devices" in RESUMABLE_DIFFERENCES
    old = RunConfig().to_dict()
    del old["devices"]
    assert RunConfig.from_dict(old).devices == 1
    assert run_config([]).devices == 1


def test_check_same_run_accepts_another_device_count(tmp_path):
    cfg = run_config([f"out_dir={tmp_path}", "num_envs=4"])
    saved = cfg.to_dict()
    del saved["devices"]  # a config.json from before the key
    (tmp_path / "config.json").write_text(json.dumps(saved))
    _check_same_run(tmp_path, RunConfig.from_dict({**saved, "devices": 2}))
    with pytest.raises(ValueError, match="seed"):
        _check_same_run(tmp_path, RunConfig.from_dict({**saved, "seed": 1}))


@pytest.mark.parametrize("environ, message", [
    ({"JAX_COORDINATOR_ADDRESS": "h0:1234"}, "JAX_NUM_PROCESSES, JAX_PROCESS_ID not"),
    ({"JAX_COORDINATOR_ADDRESS": "h0:1234", "JAX_NUM_PROCESSES": "2"}, "JAX_PROCESS_ID not"),
    ({"JAX_COORDINATOR_ADDRESS": "h0:1234", "JAX_NUM_PROCESSES": "two", "JAX_PROCESS_ID": "0"},
     "JAX_NUM_PROCESSES='two'; accepted: an int"),
    ({"JAX_COORDINATOR_ADDRESS": "h0:1234", "JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "2"},
     "JAX_PROCESS_ID=2; accepted: .* 0 <= JAX_PROCESS_ID < JAX_NUM_PROCESSES"),
])
def test_distributed_settings_are_checked_before_jax_sees_them(environ, message):
    with pytest.raises(cli.UsageError, match=message):
        initialize_distributed(environ)


def test_no_distributed_settings_is_one_process():
    assert initialize_distributed({}) is False
    assert initialize_distributed({"JAX_NUM_PROCESSES": "2"}) is False  # without a coordinator: nothing asked


# ---------------------------------------------------------------------------------------------------- two devices
SCRIPT = r"""
import dataclasses, json, sys
from pathlib import Path

sys.path.insert(0, sys.argv[2])
import jax

from copl_jax.train import Trainer, RunConfig
from copl_jax.train.run import checkpoint_manager, restore_runner, train
from test_train import tiny_grounding_params

out = Path(sys.argv[1])
assert jax.device_count() == 2, jax.devices()
base = RunConfig.from_dict(json.loads((out / "one" / "config.json").read_text()))  # the parent's one-device run
two = Trainer(dataclasses.replace(base, devices=2), grounding_params=tiny_grounding_params())
two.compile()  # both programs ahead of time, as train() does: init_seeds and train() below then reuse them
report = {}

def layout(runner):
    env, param = runner.env.hidden, jax.tree.leaves(runner.params)[0]  # [1, 4, H] and a [1, ...] weight
    return {"env_spec": list(env.sharding.spec),
            "env_shards": sorted([s.device.id, s.index[1].start, s.index[1].stop, s.data.shape[1]]
                                 for s in env.addressable_shards),
            "param_shards": [list(s.data.shape) == list(param.shape) for s in param.addressable_shards]}

report["init"] = layout(two.init_seeds())
sharded = dataclasses.replace(two.cfg, out_dir=str(out / "two"))
train(sharded, max_chunks=1, trainer=two)  # "killed" after a sharded checkpoint ...
report["restored"] = layout(restore_runner(checkpoint_manager(out / "two"), two.abstract_runner()))
train(sharded, trainer=two)  # ... and resumed from it
train(dataclasses.replace(sharded, out_dir=str(out / "moved")), trainer=two)  # the parent's one-device checkpoint
print("REPORT " + json.dumps(report))
"""


def read_rows(path):
    with open(path / "metrics.csv", newline="") as f:
        return [{k: float(v) for k, v in row.items() if k != "time_s"} for row in csv.DictReader(f)]


def test_a_run_split_over_two_devices_computes_the_one_device_run(tmp_path):
    # the one-device runs here, on test_train's tiny trainer (its programs a compile-cache hit once test_train has
    # compiled them); a child with two devices trains the same run split over both and resumes the one-device one
    one = make_tiny_trainer(tmp_path / "one")
    base = one.cfg
    train(dataclasses.replace(base, total_steps=80), trainer=one)  # 2 updates of 4 envs x 10 steps
    train(dataclasses.replace(base, out_dir=str(tmp_path / "moved"), total_steps=80), max_chunks=1, trainer=one)
    # XLA:CPU at optimisation level 0 compiles the child's tiny programs several times faster
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS="--xla_force_host_platform_device_count=2 "
               "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true")
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path), str(TESTS)], env=env, capture_output=True,
                          text=True, timeout=1500)
    assert done.returncode == 0, done.stderr[-3000:]
    report = json.loads(next(line for line in done.stdout.splitlines() if line.startswith("REPORT "))[7:])
    for where in ("init", "restored"):
        got = report[where]
        assert got["env_spec"] == ["seeds", "envs"], where
        assert got["env_shards"] == [[0, 0, 2, 2], [1, 2, 4, 2]], where  # envs 0-1 on device 0, 2-3 on device 1
        assert got["param_shards"] == [True, True], where  # the agent whole on each device

    # one device (this process) reads the split run's checkpoint: evaluation and export of a run trained on many
    _, params_one, step_one = load_run(tmp_path / "one")
    _, params_two, step_two = load_run(tmp_path / "two")
    assert step_one == step_two == 2
    assert RunConfig.from_dict(json.loads((tmp_path / "moved" / "config.json").read_text())).devices == 2
    for a, b in zip(jax.tree.leaves(params_one), jax.tree.leaves(params_two)):
        np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-6)
    manager = checkpoint_manager(tmp_path / "two")  # and resuming it on one device restores the whole state
    template = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), manager.restore(
        2, args=ocp.args.StandardRestore(fallback_sharding=jax.sharding.SingleDeviceSharding(jax.devices()[0]))))
    restored = restore_runner(manager, template)
    assert {x.sharding.device_set == {jax.devices()[0]} for x in jax.tree.leaves(restored)} == {True}

    one, two, moved = (read_rows(tmp_path / name) for name in ("one", "two", "moved"))
    assert [r["update"] for r in one] == [r["update"] for r in two] == [r["update"] for r in moved] == [1.0, 2.0]
    assert one[0]["loss"] != one[1]["loss"] and one[0]["grad_norm"] > 0
    for name in one[0]:
        a, b, c = (np.array([r[name] for r in rows]) for rows in (one, two, moved))
        # the same sums over envs, in another order: float rounding only
        np.testing.assert_allclose(b, a, rtol=1e-4, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(c, a, rtol=1e-4, atol=1e-6, err_msg=name)


# ---------------------------------------------------------------------------------------------------- two hosts
TOY = r"""
import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class State:  # a RunnerState in miniature: per-seed params, an env carry [S, B, 2], the update count
    params: jax.Array
    env: jax.Array
    update: jax.Array


def init_one(key):
    return State(params=jnp.ones(3), env=jax.random.normal(key, (8, 2)), update=jnp.int32(0))


def chunk_one(s):  # a loss over every env, one gradient step
    loss, g = jax.value_and_grad(lambda p: jnp.mean((s.env @ p[:2] - p[2]) ** 2))(s.params)
    return s.replace(params=s.params - 0.1 * g, env=s.env * 0.5, update=s.update + 1), {"loss": loss[None]}
"""

HOST = TOY + r"""
import json, sys
from copl_jax.distributed import initialize_distributed

jax.config.update("jax_cpu_collectives_implementation", "gloo")
assert initialize_distributed()
import numpy as np
import orbax.checkpoint as ocp
from copl_jax.train import sharding

mesh = sharding.make_mesh("all", 2, 8)  # 2 processes x 2 devices: 2 along seeds x 2 along envs
layout = sharding.Layout(mesh)
chunk, init = sharding.jit_programs(jax.vmap(chunk_one), lambda k: jax.lax.map(init_one, k), layout, State)
keys = jnp.stack([jax.random.PRNGKey(s) for s in range(2)])
state, first = chunk(init(keys))
manager = ocp.CheckpointManager(sys.argv[1], options=ocp.CheckpointManagerOptions(create=True))
manager.save(1, args=ocp.args.StandardSave(state))
manager.wait_until_finished()
restored = manager.restore(1, args=ocp.args.StandardRestore(jax.eval_shape(init, keys)))
rows = sorted([s.index[0].start, s.index[1].start] for s in restored.env.addressable_shards)
_, second = chunk(restored)  # (donates the restored state)
manager.close()
print("REPORT " + json.dumps({
    "mesh": sharding.describe(mesh), "local_env_rows": rows,
    "loss": [np.asarray(first["loss"]).tolist(), np.asarray(second["loss"]).tolist()]}))
"""


def test_two_processes_of_two_devices_train_one_split_state(tmp_path):
    """Two processes on this machine joined by jax.distributed (as two hosts would be), with a toy program on the
    trainer's layout: the metrics reach both, sharded checkpoints round-trip, and the numbers are one process's."""
    import socket

    with socket.socket() as s:
        s.bind(("localhost", 0))
        port = s.getsockname()[1]
    procs = []
    for pid in range(2):
        env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS="--xla_force_host_platform_device_count=2",
                   JAX_COORDINATOR_ADDRESS=f"localhost:{port}", JAX_NUM_PROCESSES="2", JAX_PROCESS_ID=str(pid))
        procs.append(subprocess.Popen([sys.executable, "-c", HOST, str(tmp_path / "ckpt")], env=env,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (_, err) in zip(procs, outs):
        assert p.returncode == 0, err[-3000:]
    reports = [json.loads(next(ln for ln in out.splitlines() if ln.startswith("REPORT "))[7:]) for out, _ in outs]

    ns = {}
    exec(TOY, ns)  # the same program, one process, one device, unsharded
    keys = jax.numpy.stack([jax.random.PRNGKey(s) for s in range(2)])
    state, first = jax.vmap(ns["chunk_one"])(jax.lax.map(ns["init_one"], keys))
    _, second = jax.vmap(ns["chunk_one"])(state)
    for pid, report in enumerate(reports):
        assert report["mesh"] == "4 cpu devices (2 along seeds x 2 along envs), 2 processes"
        # process 0 holds seed 0 (envs 0-3 and 4-7 on its two devices), process 1 seed 1
        assert report["local_env_rows"] == [[pid, 0], [pid, 4]]
        np.testing.assert_allclose(report["loss"][0], np.asarray(first["loss"]), rtol=1e-5)
        np.testing.assert_allclose(report["loss"][1], np.asarray(second["loss"]), rtol=1e-5)
