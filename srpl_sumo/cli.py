"""`srpl-sumo` command line: each stage contributes its subcommands through `add_commands`."""

from __future__ import annotations

import argparse
import importlib
import sys

# in data-flow order; each module defines add_commands(subparsers) and sets `func` on its subparsers
_COMMAND_MODULES = (
    "srpl_sumo.scenario.commands",
    "srpl_sumo.net.commands",
    "srpl_sumo.algos.commands",
    "srpl_sumo.evaluation.commands",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="srpl-sumo", description=__doc__)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name == name:
                continue
            raise
        module.add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
