"""Low-level MCAP record encoding (spec: https://mcap.dev/spec), little endian."""
from __future__ import annotations

import struct
import zlib
from collections.abc import Mapping

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x06, 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F

_U32 = struct.Struct("<I")
_REC = struct.Struct("<BQ")


def s(text: str) -> bytes:
    b = text.encode()
    return _U32.pack(len(b)) + b


def b32(data: bytes) -> bytes:
    return _U32.pack(len(data)) + data


def smap(m: Mapping[str, str]) -> bytes:
    body = b"".join(s(k) + s(v) for k, v in m.items())
    return _U32.pack(len(body)) + body


def record(op: int, body: bytes) -> bytes:
    return _REC.pack(op, len(body)) + body


def header(profile: str, library: str) -> bytes:
    return record(OP_HEADER, s(profile) + s(library))


def schema(sid: int, name: str, encoding: str, data: bytes) -> bytes:
    return record(OP_SCHEMA, struct.pack("<H", sid) + s(name) + s(encoding) + b32(data))


def channel(cid: int, sid: int, topic: str, encoding: str, metadata: Mapping[str, str]) -> bytes:
    return record(OP_CHANNEL, struct.pack("<HH", cid, sid) + s(topic) + s(encoding) + smap(metadata))


def metadata(name: str, m: Mapping[str, str]) -> bytes:
    return record(OP_METADATA, s(name) + smap(m))


def chunk(start: int, end: int, raw: bytes, compression: str, compressed: bytes, crc: bool = True) -> bytes:
    c = zlib.crc32(raw) if crc else 0
    body = struct.pack("<QQQI", start, end, len(raw), c) + s(compression) + struct.pack("<Q", len(compressed))
    return _REC.pack(OP_CHUNK, len(body) + len(compressed)) + body + compressed


def message_index(cid: int, entries: bytes) -> bytes:
    return record(OP_MESSAGE_INDEX, struct.pack("<HI", cid, len(entries)) + entries)


def chunk_index(start: int, end: int, offset: int, length: int, mi_offsets: Mapping[int, int],
                mi_length: int, compression: str, compressed_size: int, uncompressed_size: int) -> bytes:
    mi = b"".join(struct.pack("<HQ", k, v) for k, v in mi_offsets.items())
    body = (struct.pack("<QQQQ", start, end, offset, length) + _U32.pack(len(mi)) + mi
            + struct.pack("<Q", mi_length) + s(compression) + struct.pack("<QQ", compressed_size, uncompressed_size))
    return record(OP_CHUNK_INDEX, body)


def metadata_index(offset: int, length: int, name: str) -> bytes:
    return record(OP_METADATA_INDEX, struct.pack("<QQ", offset, length) + s(name))


def statistics(message_count: int, schema_count: int, channel_count: int, attachment_count: int,
               metadata_count: int, chunk_count: int, start: int, end: int, counts: Mapping[int, int]) -> bytes:
    cm = b"".join(struct.pack("<HQ", k, v) for k, v in sorted(counts.items()))
    body = struct.pack("<QHIIIIQQ", message_count, schema_count, channel_count, attachment_count,
                       metadata_count, chunk_count, start, end) + _U32.pack(len(cm)) + cm
    return record(OP_STATISTICS, body)


def summary_offset(op: int, start: int, length: int) -> bytes:
    return record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, start, length))


def data_end(crc: int = 0) -> bytes:
    return record(OP_DATA_END, _U32.pack(crc))


def footer(summary_start: int, summary_offset_start: int, summary_bytes: bytes) -> bytes:
    pre = struct.pack("<BQQQ", OP_FOOTER, 20, summary_start, summary_offset_start)
    crc = zlib.crc32(pre, zlib.crc32(summary_bytes))
    return pre + _U32.pack(crc)
