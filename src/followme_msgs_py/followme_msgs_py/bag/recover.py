"""recover(src, dst): rebuild a finished bag from a file whose writer was killed mid-write."""
from __future__ import annotations

import os
import struct
import sys
from typing import Any

from . import _records as R
from ._scan import inner_records, parse_chunk, read_map, read_str, scan
from .errors import BagError
from .writer import BagWriter


def recover(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> dict[str, Any]:
    """Copy every Schema/Channel/Metadata record and every complete, decodable chunk of ``src``
    into a new, properly closed bag ``dst`` (new summary, statistics and rosbag2 record).

    Stops at the first incomplete or corrupt record. Returns counts:
    ``{"messages", "chunks", "dropped_bytes", "truncated"}``. Raises BagError if ``src`` is not mcap.
    """
    if os.path.abspath(src) == os.path.abspath(dst):
        raise BagError("recover() needs a destination different from the source")
    try:
        with open(src, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise BagError(f"cannot read {src}: {exc.strerror}") from None
    recs, stop, problem = scan(data)
    schemas: dict[int, tuple[str, str, str]] = {}
    channels: dict[int, tuple[str, int, dict[str, str]]] = {}
    n_msgs = n_chunks = 0
    dropped = 0 if problem is None else len(data) - stop
    w = BagWriter(dst, autoflush=False)
    try:
        def handle(op: int, body: bytes) -> None:
            nonlocal n_msgs
            if op == R.OP_SCHEMA:
                sid = struct.unpack_from("<H", body, 0)[0]
                name, p = read_str(body, 2)
                enc, p = read_str(body, p)
                n = struct.unpack_from("<I", body, p)[0]
                schemas[sid] = (name, enc, body[p + 4:p + 4 + n].decode())
            elif op == R.OP_CHANNEL:
                cid, sid = struct.unpack_from("<HH", body, 0)
                topic, p = read_str(body, 4)
                _, p = read_str(body, p)
                meta, _ = read_map(body, p)
                channels[cid] = (topic, sid, meta)
                if sid not in schemas:
                    raise BagError(f"channel {topic} refers to unknown schema {sid}")
                name, _, text = schemas[sid]
                w.add_topic(topic, name, qos_yaml=meta.get("offered_qos_profiles") or None,
                            type_hash_override=meta.get("topic_type_hash") or None, definition_override=text)
            elif op == R.OP_MESSAGE:
                cid, _, log, pub = struct.unpack_from("<HIQQ", body, 0)
                if cid not in channels:
                    raise BagError(f"message on unknown channel {cid}")
                w.write_raw(channels[cid][0], log, body[22:], pub)
                n_msgs += 1
            elif op == R.OP_METADATA:
                name, p = read_str(body, 0)
                if name != "rosbag2":
                    meta, _ = read_map(body, p)
                    w.write_metadata(name, meta)

        for r in recs:
            if r.op == R.OP_DATA_END:
                break
            if r.op == R.OP_CHUNK:
                try:
                    ch = parse_chunk(r.body)
                    inner = list(inner_records(ch.raw))
                except BagError:
                    dropped += len(data) - r.offset
                    problem = problem or "corrupt chunk"
                    break
                n_chunks += 1
                for ir in inner:
                    handle(ir.op, ir.body)
            else:
                handle(r.op, r.body)
    finally:
        w.close()
    return {"messages": n_msgs, "chunks": n_chunks, "dropped_bytes": dropped, "truncated": problem is not None}


def main(argv: list[str] | None = None) -> int:
    """CLI: ``python -m followme_msgs_py.bag.recover SRC DST``; exit 2 on bad input."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m followme_msgs_py.bag.recover SRC.mcap DST.mcap", file=sys.stderr)
        return 2
    try:
        info = recover(args[0], args[1])
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"recovered {info['messages']} messages in {info['chunks']} chunks; dropped {info['dropped_bytes']} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
