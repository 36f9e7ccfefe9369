"""``key=value`` arguments as plain text, for scripts not yet converted to ``copl_jax.cli``'s typed keys."""

from __future__ import annotations

from copl_jax import cli


def parse_key_values(argv: list[str], defaults: dict[str, str], prog: str = "this command",
                     purpose: str = "") -> dict[str, str]:
    """``defaults`` updated by ``key=value`` items of ``argv`` (the values stay text); ``--help`` lists the keys,
    a bad item exits with one line naming it and the accepted keys (``copl_jax.cli.Command.parse``)."""
    command = cli.Command(prog, purpose, *(cli.Key(k, cli.Str(), v) for k, v in defaults.items()))
    return dict(command.parse(argv))
