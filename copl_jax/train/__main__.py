"""python -m copl_jax.train env=hunting [method=...] [reward=...] [grounding=...] [ppo=...] [key=value ...]"""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../conf", config_name="config", version_base=None)
def main(cfg: DictConfig) -> None:
    from copl_jax.train.config import RunConfig
    from copl_jax.train.run import RunStopped, enable_compilation_cache, train

    try:
        run_cfg = RunConfig.from_config(cfg)
    except (ValueError, TypeError) as e:
        sys.exit(f"error: {e}")
    enable_compilation_cache()
    print(f"run directory: {run_cfg.out_dir}  ({run_cfg.num_updates} updates of {run_cfg.steps_per_update} env steps"
          f" x {run_cfg.seeds} seed(s))", flush=True)
    try:
        train(run_cfg)
    except RunStopped as e:
        sys.exit(f"stopped: {e}")


if __name__ == "__main__":
    main()
