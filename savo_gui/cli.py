"""The ``savo`` command line: a thin layer over core, io and analysis.

Subcommands live in :mod:`savo_gui.commands` (one module each, each with ``register``).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__

#: subcommand modules, in the order ``savo --help`` lists them
COMMANDS = ("run", "occlude", "bench", "analyse", "export", "ensemble")


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one clear line and exit status 2
        self.exit(
            2,
            f"savo: error: {message} (see savo {self.prog.split()[-1]} --help)\n"
            if " " in self.prog
            else f"savo: error: {message}\n",
        )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="savo",
        description="SAVO Studio: grow globally optimised arterial "
        "trees in real organs (Keelan, Chung & Hague).",
    )
    parser.add_argument("--version", action="version", version=f"savo {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        try:
            mod = importlib.import_module(f"savo_gui.commands.{name}")
        except ModuleNotFoundError as e:
            if e.name != f"savo_gui.commands.{name}":
                raise
            continue
        mod.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("savo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
