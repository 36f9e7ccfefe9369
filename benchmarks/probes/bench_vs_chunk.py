"""One process: the run's chunk program vs the benchmark's update_one -> loss (what bench_stages times) vs
update_one -> everything, at the run's config, interleaved.

    python -m benchmarks.probes.bench_vs_chunk RUN_DIR [REPEATS]   # RUN_DIR: a copl_jax.train run with a checkpoint
"""
import sys, time, json
from pathlib import Path
import jax, numpy as np
from copl_jax.train.config import RunConfig
from copl_jax.train.program import Trainer

run = Path(sys.argv[1]); reps = int(sys.argv[2])
cfg = RunConfig.from_dict(json.loads((run / "config.json").read_text()))
tr = Trainer(cfg)
tr.compile(init=True)
r0 = tr.init_seeds()
one = jax.tree.map(lambda x: x[0], r0)
loss_only = jax.jit(lambda r: tr.update_one(r)[1]["loss"]).lower(one).compile()
full = jax.jit(lambda r: tr.update_one(r)).lower(one).compile()
no_nov = jax.jit(lambda r: (lambda o: (o[0].replace(novelty=r.novelty), o[1]["loss"]))(tr.update_one(r))).lower(one).compile()
print("compiled", flush=True)
res = {k: [] for k in ("chunk", "loss_only", "full", "no_novelty_state")}
state = r0
for i in range(reps + 1):
    t0 = time.time(); state, m = tr.chunk(state); jax.block_until_ready(m); d1 = time.time() - t0
    s1 = jax.tree.map(lambda x: x[0], state)
    t0 = time.time(); jax.block_until_ready(loss_only(s1)); d2 = time.time() - t0
    t0 = time.time(); jax.block_until_ready(full(s1)); d3 = time.time() - t0
    t0 = time.time(); jax.block_until_ready(no_nov(s1)); d4 = time.time() - t0
    print(f"chunk {d1:.1f}  loss_only {d2:.1f}  full {d3:.1f}  no_novelty_state {d4:.1f}", flush=True)
    if i:
        for k, d in zip(res, (d1, d2, d3, d4)): res[k].append(d)
for k, v in res.items(): print(k, f"median {np.median(v):.1f} s = {cfg.steps_per_update/np.median(v):.0f} sps")
