"""One process, interleaved: the training program and the rollout at 64 envs x 10 steps (bench_stages' shape) and
at 32 x 120 (the default run's), per env step:

    python -m benchmarks.probes.train_shapes
"""
import time
import jax, numpy as np
from benchmarks.train_programs import bench_train, bench_rollout
progs = {}
for name, f, e, s in (("train 64x10", bench_train, 64, 10), ("train 32x120", bench_train, 32, 120),
                      ("rollout 64x10", bench_rollout, 64, 10), ("rollout 32x120", bench_rollout, 32, 120),
                      ("train 64x60", bench_train, 64, 60)):
    fn, args, steps = f(e, s)
    t0 = time.time(); jax.block_until_ready(fn(*args(0))); print(name, "first call", round(time.time() - t0), flush=True)
    progs[name] = (fn, args, steps)
res = {k: [] for k in progs}
for i in range(3):
    for k, (fn, args, steps) in progs.items():
        reps = max(1, 3840 // steps)
        t0 = time.time()
        for j in range(reps):
            jax.block_until_ready(fn(*args(i * 10 + j + 1)))
        res[k].append(reps * steps / (time.time() - t0))
    print({k: round(v[-1]) for k, v in res.items()}, flush=True)
for k, v in res.items(): print(k, "median sps", round(float(np.median(v))))
