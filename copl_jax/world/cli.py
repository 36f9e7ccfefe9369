"""``key=value`` command-line arguments for the world's small scripts (the trainer uses Hydra)."""

from __future__ import annotations


def parse_key_values(argv: list[str], defaults: dict[str, str]) -> dict[str, str]:
    """``defaults`` updated by ``key=value`` items of ``argv``; a bad item exits naming it and the accepted keys."""
    args = dict(defaults)
    for a in argv:
        key, sep, value = a.partition("=")
        if not sep or key not in defaults:
            raise SystemExit(f"bad argument {a!r}; accepted: {', '.join(k + '=...' for k in defaults)}")
        args[key] = value
    return args
