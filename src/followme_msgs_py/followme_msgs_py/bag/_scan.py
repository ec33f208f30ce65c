"""Linear record scanner shared by the checker and the recovery tool, and the one chunk decoder
(:func:`parse_chunk`, :func:`decompress`) of every reader."""
from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass

import lz4.frame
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
    return bytes(b[p + 4:p + 4 + n]).decode(), p + 4 + n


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


def decompress(compression: str, data: bytes, size: int, dctx: zstandard.ZstdDecompressor | None = None) -> bytes:
    """The ``size`` bytes of a chunk's records from its ``compression`` (``zstd``, ``lz4`` or ``""``)
    and compressed ``data``: the one place a chunk is decompressed.  ``dctx``: a zstd decompressor
    to reuse across chunks.  Raises BagError for an unknown compression, a corrupt stream or a
    wrong size."""
    try:
        if compression == "zstd":
            raw = (dctx or zstandard.ZstdDecompressor()).decompress(data, max_output_size=size)
        elif compression == "lz4":
            raw = lz4.frame.decompress(data)
        elif compression == "":
            raw = bytes(data)
        else:
            raise BagError(f"unsupported chunk compression {compression!r}")
    except (zstandard.ZstdError, RuntimeError) as exc:  # lz4 raises RuntimeError
        raise BagError(f"corrupt chunk: {exc}") from None
    if len(raw) != size:
        raise BagError(f"chunk decompressed to {len(raw)} bytes, expected {size}")
    return raw


def parse_chunk(body: bytes | memoryview, *, dctx: zstandard.ZstdDecompressor | None = None,
                verify_crc: bool = True) -> ChunkInfo:
    """Decode a Chunk record body (the bytes after its opcode and length) and decompress it.
    Raises BagError if it is truncated, does not decompress or (``verify_crc``) fails its CRC."""
    try:
        start, end, usize, crc = struct.unpack_from("<QQQI", body, 0)
        comp, p = read_str(body, 28)
        n = struct.unpack_from("<Q", body, p)[0]
    except (struct.error, UnicodeDecodeError) as exc:
        raise BagError(f"corrupt chunk: {exc}") from None
    raw = decompress(comp, body[p + 8:p + 8 + n], usize, dctx)
    if verify_crc and crc and zlib.crc32(raw) != crc:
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
