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
    "keys": "keys",
    "export": "export",
    "view": "view",
    "formation": "formation",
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


def one_line(exc: BaseException) -> str:
    """The error as one line.  A YAML parser's multi-line report (quoted source, caret) becomes
    ``line L, column C: problem``; an OSError reads ``FILE: reason``."""
    text = str(exc)
    if isinstance(exc, OSError) and exc.filename and exc.strerror:  # not "[Errno 2] ...: 'x'"
        text = f"{exc.filename}: {exc.strerror}"
    if "\n" not in text:
        return text
    cause = exc.__cause__ or exc.__context__
    while cause is not None and not hasattr(cause, "problem_mark"):
        cause = cause.__cause__ or cause.__context__
    if cause is not None:  # a yaml.MarkedYAMLError
        mark, problem = getattr(cause, "problem_mark", None), getattr(cause, "problem", None) or "syntax error"
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        head = text.split(str(cause).splitlines()[0])[0].rstrip(" :(")
        return f"{head}: YAML {where}{problem}" if head else f"YAML {where}{problem}"
    return " ".join(text.split())


def _innermost(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The parser of the deepest sub-command ``args`` chose (``followme bag info`` → info's)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            chosen = action.choices.get(getattr(args, action.dest, None) or "")
            return parser if chosen is None else _innermost(chosen, args)
    return parser


def main(argv: list[str] | None = None) -> int:
    ensure_localhost_discovery()
    parser, modules = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # the sub-command's own usage, not the top-level one
        _innermost(parser, args).error(f"unrecognized arguments: {' '.join(extra)}")
    if not args.command:
        parser.print_help()
        return 2
    try:
        if getattr(args, "config", None) and hasattr(modules[args.command], "config_defaults"):
            # the file's values become the defaults: flags given on the command line still win
            sub = _innermost(parser, args)
            sub.set_defaults(**modules[args.command].config_defaults(args.config, sub))
            args = parser.parse_args(argv)
        return int(modules[args.command].run(args) or 0)
    except BrokenPipeError:  # the reader went away (`followme bag info X | head`): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (UserError, ValueError, OSError) as exc:
        # MissionError, FormationError, BagError, DecodeError and missing files are ValueError/OSError.
        if os.environ.get("FOLLOWME_DEBUG") == "1":
            raise
        print(f"followme {args.command}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"followme {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
