"""The benchmark suite: every script runs as a module from the repository root, e.g.

    python -m benchmarks.run_all                     # the supported suite (run_all.SUITE), docs/performance.md
    python -m benchmarks.bench_stages envs=64        # one script of it (key=value; --help lists the keys)
    python -m benchmarks.probes.bench_hybrid_tower   # a probe: one question, outside the suite

Shared helpers live in ``benchmarks.common``; the trainer's timed programs in ``benchmarks.train_programs``; the
Craftax pixel PPO trainer the training program is compared with in ``benchmarks.craftax_ppo``.
"""
