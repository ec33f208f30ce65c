"""check_rosbag2_compat: does an mcap file meet what rosbag2's mcap reader (and Foxglove, rosbags) expect?"""
from __future__ import annotations

import os
import re
import struct
import sys

import yaml

from . import _records as R
from ._scan import inner_records, parse_chunk, read_map, read_str, scan
from .errors import BagError
from .qos_yaml import SafeLoader, parse_qos_yaml
from .schemas import SEPARATOR, _dependencies

_HASH_RE = re.compile(r"^RIHS01_[0-9a-f]{64}$")


def _short(name: str) -> str:
    parts = name.split("/")
    return f"{parts[0]}/{parts[-1]}" if len(parts) >= 2 else name


def schema_text_problems(name: str, text: str) -> list[str]:
    """Problems with a ros2msg schema text: every referenced type must have a ``MSG:`` section."""
    sections = text.split("\n" + SEPARATOR + "\n")
    have = {_short(name)}
    bodies = [(name, sections[0])]
    for sec in sections[1:]:
        if not sec.startswith("MSG: "):
            return [f"schema {name}: dependency section does not start with 'MSG: pkg/Type'"]
        head, _, body = sec.partition("\n")
        dep = head[5:].strip()
        have.add(_short(dep))
        bodies.append((dep, body))
    missing = set()
    for owner, body in bodies:
        for dep in _dependencies(body, owner.split("/")[0]):
            if _short(dep) not in have:
                missing.add(_short(dep))
    return [f"schema {name}: text lacks dependency definition(s) {sorted(missing)}"] if missing else []


def check_rosbag2_compat(path: str | os.PathLike[str]) -> list[str]:
    """List of problems that would stop rosbag2/Foxglove/rosbags reading ``path``; empty = OK.

    Checks: magic, header profile ``ros2``, schema encoding ``ros2msg`` with full dependency text,
    channel encoding ``cdr``, ``offered_qos_profiles`` parses as a YAML list of profiles,
    ``topic_type_hash`` is an RIHS01 hash, a Statistics record, the ``rosbag2`` metadata record with
    parseable ``serialized_metadata``, zstd chunk compression, footer present.
    """
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as exc:
        return [f"cannot read {path}: {exc.strerror}"]
    try:
        recs, _, trunc = scan(data)
    except BagError as exc:
        return [str(exc)]
    problems: list[str] = []
    if trunc:
        problems.append(trunc)
    all_recs = []
    for r in recs:
        all_recs.append(r)
        if r.op == R.OP_CHUNK:
            try:
                ch = parse_chunk(r.body)
            except BagError as exc:
                problems.append(f"chunk at {r.offset}: {exc}")
                continue
            if ch.compression != "zstd":
                problems.append(f"chunk at {r.offset} uses compression {ch.compression or 'none'!r}, not 'zstd'")
            try:
                all_recs.extend(inner_records(ch.raw))
            except BagError as exc:
                problems.append(f"chunk at {r.offset}: {exc}")
    if not recs or recs[0].op != R.OP_HEADER:
        problems.append("first record is not a Header")
    else:
        profile, _ = read_str(recs[0].body, 0)
        if profile != "ros2":
            problems.append(f"header profile is {profile!r}, not 'ros2'")
    seen_schema: set[int] = set()
    seen_channel: set[int] = set()
    has_stats = has_rosbag2 = False
    chunks = 0
    for r in all_recs:
        b = r.body
        if r.op == R.OP_SCHEMA:
            sid = struct.unpack_from("<H", b, 0)[0]
            if sid in seen_schema:
                continue
            seen_schema.add(sid)
            name, p = read_str(b, 2)
            enc, p = read_str(b, p)
            n = struct.unpack_from("<I", b, p)[0]
            text = b[p + 4:p + 4 + n].decode(errors="replace")
            if enc != "ros2msg":
                problems.append(f"schema {name}: encoding {enc!r}, not 'ros2msg'")
            elif not text.strip():
                problems.append(f"schema {name}: empty message definition")
            else:
                problems += schema_text_problems(name, text)
        elif r.op == R.OP_CHANNEL:
            cid = struct.unpack_from("<H", b, 0)[0]
            if cid in seen_channel:
                continue
            seen_channel.add(cid)
            topic, p = read_str(b, 4)
            enc, p = read_str(b, p)
            meta, _ = read_map(b, p)
            if enc != "cdr":
                problems.append(f"channel {topic}: message encoding {enc!r}, not 'cdr'")
            if "offered_qos_profiles" not in meta:
                problems.append(f"channel {topic}: no offered_qos_profiles metadata")
            else:
                try:
                    parse_qos_yaml(meta["offered_qos_profiles"])
                except BagError as exc:
                    problems.append(f"channel {topic}: {exc}")
            h = meta.get("topic_type_hash")
            if not h:
                problems.append(f"channel {topic}: no topic_type_hash metadata")
            elif not _HASH_RE.match(h):
                problems.append(f"channel {topic}: topic_type_hash {h!r} is not an RIHS01 hash")
        elif r.op == R.OP_STATISTICS:
            has_stats = True
        elif r.op == R.OP_CHUNK:
            chunks += 1
        elif r.op == R.OP_METADATA:
            name, p = read_str(b, 0)
            if name == "rosbag2":
                meta, _ = read_map(b, p)
                if "serialized_metadata" not in meta:
                    problems.append("rosbag2 metadata record lacks 'serialized_metadata'")
                else:
                    try:
                        md = yaml.load(meta["serialized_metadata"], Loader=SafeLoader)
                        if not isinstance(md, dict) or "version" not in md or "topics_with_message_count" not in md:
                            raise ValueError("missing version/topics_with_message_count")
                        has_rosbag2 = True
                    except (yaml.YAMLError, ValueError) as exc:
                        problems.append(f"rosbag2 serialized_metadata unreadable: {exc}".replace("\n", " "))
    if not has_stats:
        problems.append("no Statistics record")
    if not has_rosbag2 and not any(p.startswith("rosbag2 ") for p in problems):
        problems.append("no 'rosbag2' metadata record")
    if chunks == 0 and any(r.op == R.OP_MESSAGE for r in recs):
        problems.append("messages are not chunked")
    return problems


def main(argv: list[str] | None = None) -> int:
    """CLI: ``python -m followme_msgs_py.bag.checker FILE...``; exit 0 OK, 1 problems, 2 bad input."""
    args = sys.argv[1:] if argv is None else argv
    if not args:
        print("usage: python -m followme_msgs_py.bag.checker FILE.mcap...", file=sys.stderr)
        return 2
    rc = 0
    for a in args:
        if not os.path.isfile(a):
            print(f"error: {a}: no such file", file=sys.stderr)
            return 2
        probs = check_rosbag2_compat(a)
        for p in probs:
            print(f"{a}: {p}")
        if not probs:
            print(f"{a}: OK")
        rc = rc or (1 if probs else 0)
    return rc


if __name__ == "__main__":
    sys.exit(main())
