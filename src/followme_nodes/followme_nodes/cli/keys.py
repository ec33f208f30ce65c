"""``followme keys new FILE`` / ``followme keys show FILE``: the swarm key that signs every protocol frame."""
from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("keys", help="swarm keys: make one, show its fingerprint",
                       description="The per-swarm key (HMAC-SHA256) that authenticates every protocol frame. "
                                   "Copy the same file (mode 0600) to every vehicle of the swarm.")
    s = p.add_subparsers(dest="keys_command", metavar="ACTION")
    s.required = True
    n = s.add_parser("new", help="write a new random key to FILE (mode 0600; refuses to replace a file)")
    n.add_argument("file", metavar="FILE")
    n.add_argument("--force", action="store_true", help="replace FILE if it exists")
    sh = s.add_parser("show", help="check FILE and print its fingerprint (never the key)")
    sh.add_argument("file", metavar="FILE")


def run(args: argparse.Namespace) -> int:
    # lazy: loaded when this command runs, so followme and its other commands start without it
    from followme_msgs_py.auth import load_key, write_key

    if args.keys_command == "new":
        key = write_key(args.file, overwrite=args.force)  # KeyFileError is a ValueError: one line, exit 2
        print(f"wrote {args.file} (mode 0600), fingerprint {key.fingerprint}")
    else:
        key = load_key(args.file)
        print(f"{args.file}: fingerprint {key.fingerprint}")
    return 0
