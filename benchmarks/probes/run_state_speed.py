"""Time trainer.chunk from a fresh init vs from a real run's checkpointed state (same program), interleaved.

    python -m benchmarks.probes.run_state_speed RUN_DIR [REPEATS]   # RUN_DIR: a copl_jax.train run with a checkpoint
"""
import sys, time, json
from pathlib import Path
import jax, numpy as np
from copl_jax.train.config import RunConfig
from copl_jax.train.program import Trainer
from copl_jax.train import run as runmod

run = Path(sys.argv[1]); reps = int(sys.argv[2]) if len(sys.argv) > 2 else 3
cfg = RunConfig.from_dict(json.loads((run / "config.json").read_text()))
tr = Trainer(cfg)
print("compile", tr.compile(init=True), flush=True)
fresh = tr.init_seeds()
m = runmod.checkpoint_manager(run)
trained = runmod.restore_runner(m, tr.abstract_runner())
m.close()
def t(r):
    t0 = time.time(); r2, met = tr.chunk(r); jax.block_until_ready(r2); return time.time() - t0, r2, met
# warm both
_, fresh, _ = t(fresh); _, trained, _ = t(trained)
res = {"fresh": [], "trained": []}
for i in range(reps):
    for name in ("fresh", "trained"):
        r = fresh if name == "fresh" else trained
        dt, r2, met = t(r)
        res[name].append(dt)
        if name == "fresh": fresh = r2
        else: trained = r2
        print(name, f"{dt:.1f}s", f"{cfg.steps_per_update/dt:.0f} sps", "episodes", float(np.asarray(met['episodes']).sum()), flush=True)
for k, v in res.items(): print(k, "median", np.median(v), cfg.steps_per_update / np.median(v), "sps")
