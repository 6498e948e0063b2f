"""The ``bimanual`` command line: one dispatcher, each package registers its own sub-commands.

Each registering module exposes ``register(subparsers) -> None`` and sets ``func`` on its parsers
(``parser.set_defaults(func=...)``); the function receives the parsed ``argparse.Namespace`` and
returns a process exit code. Heavy imports happen inside those functions so that ``bimanual --help``
stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# Modules that contribute sub-commands, in help order. A module missing here is a bug, not optional.
_COMMAND_MODULES: tuple[str, ...] = (
    "server.serve_cli",
    "sim.cli",
    "learning.cli",
    "server.study.cli",
)


def build_parser() -> argparse.ArgumentParser:
    """Return the full ``bimanual`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="bimanual",
        description="Teach a two-arm robot a contact-rich insertion by demonstration.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in _COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``bimanual`` console script."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
