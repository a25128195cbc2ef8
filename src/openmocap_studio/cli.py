"""``openmocap-studio``: the studio (default) and its headless commands.

Command line contract: ../shared/specs/file-formats.md §6 (names, options, exit
codes: 0 success, 2 bad input or usage, 1 internal error).
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
import traceback
from collections.abc import Sequence

from openmocap_studio import __version__
from openmocap_studio.errors import InputError

# Subcommand modules under openmocap_studio.commands, in help order.
COMMANDS = ("synth", "process", "markerset", "calibrate", "clean", "export", "node", "keys")


class _Parser(argparse.ArgumentParser):
    """argparse that reports usage errors as one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="openmocap-studio",
        description="Open-source optical motion capture: synthetic rig, takes, calibration, TRC.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    from openmocap_studio.commands.capture import add_top_level_options

    add_top_level_options(parser)
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"openmocap_studio.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"openmocap_studio.commands.{name}":
                raise
            continue  # a command still being built in this checkout
        module.add_parser(sub)
    return parser


def interruptible() -> None:
    """Ctrl+C (SIGINT) stops every command, also one started with SIGINT ignored
    (a shell script's background job starts so): Python would then never raise
    KeyboardInterrupt, and a node or a capture could only be killed, losing its
    summary (and a capture its last frames)."""
    in_main = threading.current_thread() is threading.main_thread()
    if in_main and signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def main(argv: Sequence[str] | None = None) -> int:
    interruptible()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        # No subcommand: the studio (its window, or the headless capture).
        args.command = "capture" if args.headless else "studio"
        args.func = _run_studio
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        print(f"openmocap-studio {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"openmocap-studio {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal error: short report, exit 1
        print(f"openmocap-studio {args.command}: internal error: {exc!r}", file=sys.stderr)
        traceback.print_exc(limit=3, file=sys.stderr)
        return 1


def _run_studio(args: argparse.Namespace) -> int:
    if args.headless:
        from openmocap_studio.commands.capture import run

        return run(args)
    from openmocap_studio.commands.capture import configure_studio_core
    from openmocap_studio.gui.app import main as gui_main

    return gui_main(args, lambda core: configure_studio_core(core, args))


if __name__ == "__main__":
    sys.exit(main())
