"""Linear record scanner shared by the checker and the recovery tool."""
from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass

import zstandard

from . import _records as R
from .errors import BagError


@dataclass
class Rec:
    """One top-level record: opcode, file offset, body bytes."""

    op: int
    offset: int
    body: bytes


def read_str(b: bytes, p: int) -> tuple[str, int]:
    n = struct.unpack_from("<I", b, p)[0]
    return b[p + 4:p + 4 + n].decode(), p + 4 + n


def read_map(b: bytes, p: int) -> tuple[dict[str, str], int]:
    n = struct.unpack_from("<I", b, p)[0]
    end = p + 4 + n
    p += 4
    out = {}
    while p < end:
        k, p = read_str(b, p)
        v, p = read_str(b, p)
        out[k] = v
    return out, end


def scan(data: bytes) -> tuple[list[Rec], int, str | None]:
    """Records after the leading magic until the end, the footer, or the first incomplete record.

    Returns (records, offset where scanning stopped, problem or None when a footer+magic ended it).
    """
    if data[:8] != R.MAGIC:
        raise BagError("not an mcap file (bad magic)")
    p = 8
    recs: list[Rec] = []
    while True:
        if p + 9 > len(data):
            return recs, p, "file ends without footer (truncated)"
        op, n = struct.unpack_from("<BQ", data, p)
        if p + 9 + n > len(data):
            return recs, p, f"record 0x{op:02x} at {p} is incomplete (truncated)"
        recs.append(Rec(op, p, data[p + 9:p + 9 + n]))
        p += 9 + n
        if op == R.OP_FOOTER:
            if data[p:p + 8] != R.MAGIC:
                return recs, p, "footer not followed by magic"
            return recs, p, None


@dataclass
class ChunkInfo:
    start: int
    end: int
    usize: int
    crc: int
    compression: str
    raw: bytes


def parse_chunk(body: bytes) -> ChunkInfo:
    """Decode a Chunk record body (raises BagError if it does not decompress or fails its CRC)."""
    try:
        start, end, usize, crc = struct.unpack_from("<QQQI", body, 0)
        comp, p = read_str(body, 28)
        n = struct.unpack_from("<Q", body, p)[0]
        data = body[p + 8:p + 8 + n]
        if comp == "zstd":
            raw = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        elif comp == "lz4":
            import lz4.frame

            raw = lz4.frame.decompress(data)
        elif comp == "":
            raw = data
        else:
            raise BagError(f"unsupported chunk compression {comp!r}")
    except (struct.error, zstandard.ZstdError, UnicodeDecodeError, RuntimeError) as exc:
        raise BagError(f"corrupt chunk: {exc}") from None
    if len(raw) != usize:
        raise BagError(f"chunk decompressed to {len(raw)} bytes, expected {usize}")
    if crc and zlib.crc32(raw) != crc:
        raise BagError("chunk CRC mismatch")
    return ChunkInfo(start, end, usize, crc, comp, raw)


def inner_records(raw: bytes) -> Iterator[Rec]:
    """Records inside a decompressed chunk."""
    p = 0
    while p + 9 <= len(raw):
        op, n = struct.unpack_from("<BQ", raw, p)
        if p + 9 + n > len(raw):
            raise BagError("record inside chunk overruns the chunk")
        yield Rec(op, p, raw[p + 9:p + 9 + n])
        p += 9 + n
