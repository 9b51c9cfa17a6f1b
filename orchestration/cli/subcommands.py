"""The registry of the ``timoshenko-cosim`` subcommands.

Each subcommand is a module of this package with the same shape: ``NAME`` (what one types),
``HELP`` (its line in ``timoshenko-cosim --help``), ``DESCRIPTION`` (the top of its own
``--help``, or None), ``add_arguments(parser)`` and ``run(args) -> int`` (the exit status).
The parser, the tests that try every subcommand and the documentation's synopsis all take the
list from :data:`SUBCOMMANDS`; a new subcommand is a module and one entry here.
"""

from __future__ import annotations

from . import build, compare, container, figures, host_env, new, params, reproduce, run, ssp, sweep

#: the subcommands, in the order ``timoshenko-cosim --help`` lists them
SUBCOMMANDS = (build, new, host_env, ssp, run, compare, params, sweep, figures, reproduce, container)


def names() -> list[str]:
    """The subcommands' names, in the order of :data:`SUBCOMMANDS`."""
    return [subcommand.NAME for subcommand in SUBCOMMANDS]
