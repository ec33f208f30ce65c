"""Fast access to the raw CDR of a few topics of a big bag.

``BagReader.raw_messages`` walks every record of every chunk in Python; in a recorded flight the
protocol carriers and state strings share their chunks with tens of thousands of Odometry
messages, so that costs seconds.  :func:`scan_topics` instead decompresses each chunk once and
jumps straight to the wanted messages through the chunk's Message Index records (the same
layout rosbag2's mcap storage writes), so the cost is one decompression per chunk plus numpy
gathers.  Files without chunk indexes fall back to ``BagReader.raw_messages``.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np
import zstandard
from mcap.reader import make_reader

from . import _records as R
from ._scan import parse_chunk
from .errors import BagError

_MSG_HEAD = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, log time, publish time


@dataclass
class RawTopic:
    """Messages of one topic in log-time order.

    ``log_ns`` (M,) int64; ``head`` (M, W) uint8: the first W bytes of each message's CDR (zero
    padded); ``size`` (M,) int64 CDR lengths; ``data``: the full CDR bytes of each message when
    asked for (``full=True``), else None.
    """

    topic: str
    log_ns: np.ndarray
    head: np.ndarray
    size: np.ndarray
    data: list[bytes] | None = None

    def __len__(self) -> int:
        return int(self.log_ns.shape[0])


def scan_topics(reader, topics: list[str], width: int = 64,
                full: set[str] | frozenset = frozenset()) -> dict[str, RawTopic]:
    """Raw messages of ``topics`` (names present in ``reader.topics``) from an open BagReader.

    ``width``: bytes of each message's CDR returned in ``head``; topics in ``full`` also get every
    message's complete CDR in ``data``.  Raises BagError (a ValueError) for a corrupt chunk.
    """
    wanted = {reader.topics[t].channel_id: t for t in topics if t in reader.topics}
    parts: dict[int, list[tuple[np.ndarray, np.ndarray, np.ndarray, list[bytes] | None]]] = {c: [] for c in wanted}
    with open(reader.path, "rb") as f:
        # BagReader has parsed the summary already; re-read it only if that ever changes
        summary = getattr(reader, "_summary", None)
        if summary is None or not hasattr(summary, "chunk_indexes"):
            try:
                summary = make_reader(f).get_summary()
            except Exception as exc:
                raise BagError(f"{reader.path}: cannot read the summary: {exc}") from None
        chunk_indexes = list(summary.chunk_indexes) if summary is not None else []
        if not chunk_indexes and reader.message_count:
            return _fallback(reader, wanted, width, full)
        dctx = zstandard.ZstdDecompressor()
        for ci in chunk_indexes:
            need = [c for c in ci.message_index_offsets if c in wanted]
            if not need:
                continue
            # the chunk and its message indexes, which follow it, in one read
            f.seek(ci.chunk_start_offset)
            block = f.read(ci.chunk_length + ci.message_index_length)
            if not block or block[0] != R.OP_CHUNK:
                raise BagError(f"{reader.path}: no chunk record at byte {ci.chunk_start_offset}")
            try:
                raw = parse_chunk(memoryview(block)[9:ci.chunk_length], dctx=dctx, verify_crc=False).raw
            except BagError as exc:
                raise BagError(f"{reader.path}: chunk at byte {ci.chunk_start_offset}: {exc}") from None
            offs, labels = [], []
            for cid in need:
                q = ci.message_index_offsets[cid] - ci.chunk_start_offset
                if q < 0 or q + 15 > len(block) or block[q] != R.OP_MESSAGE_INDEX:
                    raise BagError(f"{reader.path}: bad message index at byte {ci.message_index_offsets[cid]}")
                nbytes = struct.unpack_from("<I", block, q + 11)[0]
                ent = np.frombuffer(block, dtype="<u8", count=2 * (nbytes // 16), offset=q + 15).reshape(-1, 2)
                offs.append(ent[:, 1].astype(np.int64))
                labels.append(np.full(len(ent), cid, np.int32))
            off = np.concatenate(offs)
            if off.size == 0:
                continue
            lab = np.concatenate(labels)
            buf = np.frombuffer(raw, dtype=np.uint8)
            last = len(raw) - 1
            if np.any(off + _MSG_HEAD > len(raw)) or np.any(buf[np.minimum(off, last)] != R.OP_MESSAGE):
                raise BagError(f"{reader.path}: message index points outside its chunk")
            rlen8 = buf[(off + 1)[:, None] + np.arange(8)].copy().view("<u8").reshape(-1).astype(np.int64)
            log = buf[(off + 15)[:, None] + np.arange(8)].copy().view("<u8").reshape(-1).astype(np.int64)
            size = rlen8 - (_MSG_HEAD - 9)
            d0 = off + _MSG_HEAD
            head = buf[np.minimum(d0[:, None] + np.arange(width), last)]
            head[np.arange(width)[None, :] >= size[:, None]] = 0
            for cid in need:
                m = lab == cid
                if not m.any():
                    continue
                data = None
                if wanted[cid] in full:
                    data = [raw[a:a + b] for a, b in zip(d0[m].tolist(), size[m].tolist())]
                parts[cid].append((log[m], head[m], size[m], data))
    return {wanted[c]: _join(wanted[c], p, width, wanted[c] in full) for c, p in parts.items()}


def _join(topic: str, parts: list, width: int, full: bool) -> RawTopic:
    if not parts:
        return RawTopic(topic, np.zeros(0, np.int64), np.zeros((0, width), np.uint8), np.zeros(0, np.int64),
                        [] if full else None)
    log = np.concatenate([p[0] for p in parts])
    head = np.concatenate([p[1] for p in parts])
    size = np.concatenate([p[2] for p in parts])
    order = np.argsort(log, kind="stable")
    data = None
    if full:
        flat = [d for p in parts for d in p[3]]
        data = [flat[i] for i in order.tolist()]
    return RawTopic(topic, log[order], head[order], size[order], data)


def _fallback(reader, wanted: dict[int, str], width: int, full: set[str] | frozenset) -> dict[str, RawTopic]:
    rows: dict[str, list[tuple[int, bytes]]] = {t: [] for t in wanted.values()}
    for topic, t, data in reader.raw_messages(list(rows)):
        rows[topic].append((t, bytes(data)))
    out = {}
    for topic, r in rows.items():
        log = np.array([x[0] for x in r], dtype=np.int64)
        head = np.zeros((len(r), width), np.uint8)
        for i, (_, d) in enumerate(r):
            head[i, :min(width, len(d))] = np.frombuffer(d[:width], np.uint8)
        out[topic] = RawTopic(topic, log, head, np.array([len(x[1]) for x in r], np.int64),
                              [x[1] for x in r] if topic in full else None)
    return out
