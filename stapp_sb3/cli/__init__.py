"""``stapp``: the command line. Each module of this package is one subcommand.

A subcommand module defines ``COMMAND`` (its name), ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``. The CLI holds no logic a library user would need: every command calls the library.
"""

from __future__ import annotations

import argparse
import pkgutil
import sys
import warnings
from importlib import import_module

from stapp_sb3.version import __version__


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="stapp", description="Multi-UAV target assignment and path planning (STAPP).")
    parser.add_argument("--version", action="version", version=f"stapp_sb3 {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module_info in sorted(pkgutil.iter_modules(__path__), key=lambda info: info.name):
        if module_info.name.startswith("_"):
            continue
        module = import_module(f"{__name__}.{module_info.name}")
        subparser = subparsers.add_parser(module.COMMAND, help=module.HELP, description=module.HELP)
        module.add_arguments(subparser)
        subparser.set_defaults(run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    formatwarning = warnings.formatwarning
    # A library's warning is one line on the terminal, as an error is (not Python's file:line and source line).
    warnings.formatwarning = lambda message, *_, **__: f"stapp {args.command}: warning: {message}\n"
    try:
        return int(args.run(args) or 0)
    except (ValueError, FileNotFoundError) as error:
        print(f"stapp {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"stapp {args.command}: interrupted", file=sys.stderr)
        return 130
    finally:
        warnings.formatwarning = formatwarning


if __name__ == "__main__":
    sys.exit(main())
