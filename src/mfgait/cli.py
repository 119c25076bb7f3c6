"""mfgait: learn humanoid gait feedback gains with Multi-Fidelity Entropy Search.

The ``mfgait`` command line.

The sub-commands live in :mod:`mfgait.commands`; this module wires them up and turns user errors
(:class:`mfgait.errors.MfgaitError`) into a one-line message and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from mfgait import __version__, interrupts
from mfgait.commands import COMMAND_MODULES
from mfgait.errors import MfgaitError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own errors: exit 2 with usage
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mfgait", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"mfgait {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for modname in COMMAND_MODULES:
        importlib.import_module(modname).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    again = f"mfgait {args.command}: interrupted again: stopped at once; everything told so far is stored."
    try:
        with interrupts.second_interrupt_exits(again):  # Ctrl-C cleans up; a further Ctrl-C exits at once
            return int(args.func(args) or 0)
    except MfgaitError as exc:
        print(f"mfgait {args.command}: error: {exc}", file=sys.stderr)
        return int(getattr(exc, "exit_status", 2))
    except KeyboardInterrupt:
        print(f"mfgait {args.command}: interrupted; everything told so far is stored.", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
