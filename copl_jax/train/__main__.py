"""python -m copl_jax.train env=hunting [method=...] [reward=...] [grounding=...] [ppo=...] [key=value ...]

``--help`` lists the groups and keys. The command line is checked whole before Hydra starts the run (one line per
refusal, no traceback); an error during the run is one line too (``COPL_JAX_DEBUG=1`` shows the traceback).
Hydra's own flags (``--cfg job``, ``--hydra-help``, ``-m``, ...) go to Hydra unchanged.
"""

from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig


@hydra.main(config_path="../conf", config_name="config", version_base=None)
def hydra_main(cfg: DictConfig) -> None:
    from copl_jax import cli
    from copl_jax.train.config import RunConfig
    from copl_jax.train.run import RunStopped, enable_compilation_cache, train

    with cli.user_errors():
        run_cfg = RunConfig.from_config(cfg)
    enable_compilation_cache()
    print(f"run directory: {run_cfg.out_dir}  ({run_cfg.num_updates} updates of {run_cfg.steps_per_update} env steps"
          f" x {run_cfg.seeds} seed(s))", flush=True)
    with cli.user_errors():
        try:
            train(run_cfg)
        except RunStopped as e:  # a NaN or another fatal problem; the last good checkpoint is kept
            sys.exit(f"stopped: {e}")


def main() -> None:
    from copl_jax import cli
    from copl_jax.distributed import initialize_distributed

    argv = sys.argv[1:]
    if not any(a in ("-h", "--help") for a in argv):
        # several hosts (JAX_COORDINATOR_ADDRESS, ...): joined before the imports below put arrays on a device
        with cli.user_errors():
            initialize_distributed()
    from copl_jax.train.config import run_config, train_help

    if any(a in ("-h", "--help") for a in argv):
        print(train_help())
        return
    if not any(a.startswith("-") for a in argv):  # with Hydra's flags (-m, --cfg, ...) Hydra checks alone
        with cli.user_errors():
            try:
                run_config(argv)
            except cli.UsageError as e:
                print(f"error: {e}", file=sys.stderr)
                raise SystemExit(cli.USAGE_EXIT) from None
    hydra_main()


if __name__ == "__main__":
    main()
