"""One chunk decoder: every reader of chunks (the odometry arrays, the raw topic scan, the checker)
decompresses through it and reports a damaged chunk as one BagError."""
from __future__ import annotations

import struct

import pytest

from followme_msgs_py.bag import BagError, BagReader, BagWriter, check_rosbag2_compat
from followme_msgs_py.bag import _records as R
from followme_msgs_py.bag._scan import decompress, parse_chunk, scan
from followme_msgs_py.bag.cdr import encode_odometry
from followme_msgs_py.bag.rawscan import scan_topics


def _bag(path, compression: str = "zstd", n: int = 200):
    with BagWriter(path, chunk_size=4000, compression=compression) as w:
        w.add_topic("/uav1/odom", "nav_msgs/msg/Odometry")
        for i in range(n):
            w.write_raw("/uav1/odom", i * 10_000_000, encode_odometry(i, "map", "uav1/base_link", (float(i), 0.0, 0.0)))
    return path


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
def test_every_reader_gets_the_same_records(tmp_path, compression):
    bag = _bag(tmp_path / "b.mcap", compression)
    with BagReader(bag) as r:
        x = r.odometry_arrays()["/uav1/odom"].x
        raw = scan_topics(r, ["/uav1/odom"], width=8)["/uav1/odom"]
    assert list(x) == [float(i) for i in range(200)] and len(raw) == 200
    chunks = [parse_chunk(rec.body) for rec in scan(bag.read_bytes())[0] if rec.op == R.OP_CHUNK]
    assert len(chunks) > 2 and {c.compression for c in chunks} == {compression}


def _damage_first_chunk(path) -> None:
    data = bytearray(path.read_bytes())
    first = next(rec for rec in scan(bytes(data))[0] if rec.op == R.OP_CHUNK)
    body = first.body
    clen = struct.unpack_from("<I", body, 28)[0]
    at = first.offset + 9 + 28 + 4 + clen + 8 + 4  # a few bytes into the compressed stream
    data[at:at + 16] = b"\xff" * 16
    path.write_bytes(bytes(data))


def test_a_damaged_chunk_is_one_bag_error_everywhere(tmp_path):
    bag = _bag(tmp_path / "b.mcap")
    _damage_first_chunk(bag)
    with BagReader(bag) as r:
        with pytest.raises(BagError, match="chunk"):
            r.odometry_arrays()
        with pytest.raises(BagError, match="chunk"):
            scan_topics(r, ["/uav1/odom"])
    assert any("chunk" in p for p in check_rosbag2_compat(bag))


def test_decompress_refuses_unknown_codecs_and_wrong_sizes():
    with pytest.raises(BagError, match="unsupported"):
        decompress("brotli", b"x", 1)
    with pytest.raises(BagError, match="expected 5"):
        decompress("", b"abc", 5)
    with pytest.raises(BagError, match="corrupt"):
        decompress("zstd", b"not zstd at all", 10)


def test_chunk_indexes_past_the_memory_bound_spill_and_still_reach_the_summary(tmp_path, monkeypatch):
    """A long recording keeps its Chunk Index records in a temporary file, not in memory; the
    summary the official mcap reader sees is the same either way."""
    from mcap.reader import make_reader

    import followme_msgs_py.bag.writer as writer
    monkeypatch.setattr(writer, "CHUNK_INDEX_IN_MEMORY_BYTES", 256)
    bag = _bag(tmp_path / "spilled.mcap", n=400)
    with BagWriter(tmp_path / "probe.mcap", chunk_size=4000) as w:
        spool = w._chunk_index_spool
        w.add_topic("/uav1/odom", "nav_msgs/msg/Odometry")
        for i in range(400):
            w.write_raw("/uav1/odom", i * 10_000_000, encode_odometry(i, "map", "uav1/base_link", (float(i), 0.0, 0.0)))
        assert spool._rolled  # past 256 bytes the records live on disk
    with open(bag, "rb") as f:
        summary = make_reader(f).get_summary()
        chunks = summary.chunk_indexes
        assert summary.statistics.chunk_count == len(chunks) > 10
        assert [c.message_start_time for c in chunks] == sorted(c.message_start_time for c in chunks)
        f.seek(0)
        xs = [m.log_time for _, _, m in make_reader(f).iter_messages()]
    assert xs == [i * 10_000_000 for i in range(400)]
