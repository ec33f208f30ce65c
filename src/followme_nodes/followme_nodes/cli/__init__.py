"""The ``followme`` command line: bring-up, tools and analysis.

Each sub-command lives in its own module with ``add_parser(subparsers)`` and ``run(args) -> int``.
Errors the user can fix (bad parameters, missing files) print one line and exit 2.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from followme_msgs_py.env import ensure_localhost_discovery

# sub-command name -> module (imported lazily so `followme --help` stays fast)
COMMANDS = {
    "fly": "fly",
    "demo": "demo",
    "echo": "echo",
    "trace": "trace",
    "analyze": "analyze",
    "replay": "replay",
    "bag": "bag",
    "sweep": "sweep",
}


class UserError(Exception):
    """A problem with the user's input: reported as one line, exit code 2."""


def build_parser() -> tuple[argparse.ArgumentParser, dict]:
    parser = argparse.ArgumentParser(prog="followme", description="FollowMe swarm: fly, record, replay, analyse.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    modules = {}
    for name, modname in COMMANDS.items():
        try:
            mod = importlib.import_module(f"{__name__}.{modname}")
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.endswith(f"cli.{modname}"):
                continue  # not built yet
            raise
        mod.add_parser(sub)
        modules[name] = mod
    return parser, modules


def main(argv: list[str] | None = None) -> int:
    ensure_localhost_discovery()
    parser, modules = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help()
        return 2
    try:
        return int(modules[args.command].run(args) or 0)
    except (UserError, ValueError, OSError) as exc:
        # MissionError, FormationError, BagError, DecodeError and missing files are ValueError/OSError.
        if os.environ.get("FOLLOWME_DEBUG") == "1":
            raise
        print(f"followme {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"followme {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
