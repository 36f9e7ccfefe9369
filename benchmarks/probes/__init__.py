"""Probes: scripts outside the suite, each answering one question (docs/performance.md, "Probes"); their results
are in ``benchmarks/probes/results/``. Run from the repository root: ``python -m benchmarks.probes.NAME``."""
