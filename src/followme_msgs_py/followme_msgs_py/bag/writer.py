"""BagWriter: mcap files laid out the way rosbag2 (Jazzy, rosbag2_storage_mcap) writes them.

* header profile ``ros2``; one ``ros2msg`` Schema per type holding the full dependency text;
* one Channel per topic, message encoding ``cdr``, metadata ``offered_qos_profiles`` (v9 YAML string)
  and ``topic_type_hash`` (RIHS01);
* messages in zstd-compressed Chunks, each followed by its Message Index records;
* at close: the ``rosbag2`` Metadata record (``serialized_metadata`` = the BagMetadata YAML,
  version 9, plus ``ROS_DISTRO``), DataEnd, and a summary with Schemas, Channels, Statistics, Chunk
  Indexes, Metadata Indexes and Summary Offsets, Footer, magic.

Crash safety: Schema, Channel and Metadata records go to the data section (outside chunks) and are
flushed to the OS as soon as they are added; a chunk is flushed when it reaches ``chunk_size`` bytes
OR when its first message was added ``max_chunk_age_s`` seconds of **wall time** (monotonic clock)
ago, checked on every write and, unless ``autoflush=False``, by a background timer thread. After
SIGKILL the file therefore holds everything up to the last complete chunk; ``recover()`` turns it
into a finished bag.

Times are integer nanoseconds (``log_time_ns`` = receive/record time, as rosbag2's recv_timestamp).
"""
from __future__ import annotations

import json
import os
import struct
import tempfile
import threading
import time
from array import array
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import lz4.frame
import numpy as np
import yaml
import zstandard

from followme_core.headings import compass_to_quaternion

from . import _records as R
from .cdr import encode_odometry_group, odometry_size, same_length_groups
from .errors import BagError
from .qos_yaml import SafeDumper, SafeLoader, check_qos_yaml, default_qos_yaml, dump_qos, qos_dict_from_profile
from .schemas import get_message, message_definition, msgtype_of, normalize_type, type_hash

LIBRARY = "followme_msgs_py.bag 0.1.0 (rosbag2_storage_mcap layout)"
MISSION_RECORD = "followme_mission"
ROS_DISTRO = "jazzy"
CHUNK_INDEX_IN_MEMORY_BYTES = 1 << 20  # past this, Chunk Index records spill to a temporary file
_MSG_HDR = struct.Struct("<BQHIQQ")
_MSG_DTYPE = np.dtype([("op", "u1"), ("len", "<u8"), ("cid", "<u2"), ("seq", "<u4"),
                       ("log", "<u8"), ("pub", "<u8")])
_U64_MAX = 2**64 - 1


def _serialize(msg: Any) -> bytes:
    # lazy: rclpy only to serialize message objects; raw writes (both engines' recorders) do without it
    from rclpy.serialization import serialize_message

    return serialize_message(msg)


def encode_mission(mission: Mapping[str, Any]) -> dict[str, str]:
    """Mission dict -> mcap metadata map: each top-level key's value as JSON text."""
    if not isinstance(mission, Mapping):
        raise BagError(f"mission must be a dict, got {type(mission).__name__}")
    out = {}
    for k, v in mission.items():
        if not isinstance(k, str):
            raise BagError(f"mission keys must be strings, got {k!r}")
        try:
            out[k] = json.dumps(v, sort_keys=True, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise BagError(f"mission value for {k!r} is not JSON-able: {exc}") from None
    return out


class _Channel:
    __slots__ = ("cid", "topic", "msgtype", "qos", "hash", "cls")

    def __init__(self, cid: int, topic: str, msgtype: str, qos: str, thash: str) -> None:
        self.cid, self.topic, self.msgtype, self.qos, self.hash = cid, topic, msgtype, qos, thash
        self.cls: Any = None


class BagWriter:
    """Write a rosbag2-compatible mcap file. Use as a context manager or call ``close()``.

    Args:
        path: output file (conventionally ``*.mcap``); overwritten.
        chunk_size: flush a chunk when its uncompressed size reaches this many bytes.
        max_chunk_age_s: flush a chunk this many wall-clock seconds after its first message.
        mission: optional experiment description, written at once as the ``followme_mission`` record.
        compression: ``"zstd"`` (default, as required here), ``"lz4"`` or ``""``.
        zstd_level: zstd level (default 1: ~2.5x faster than 3 at the same size on odometry).
        fsync: also ``os.fsync`` after each chunk (survives power loss, slower).
        autoflush: run a daemon timer that flushes aged chunks even when no message arrives.
    """

    def __init__(self, path: str | os.PathLike[str], chunk_size: int = 768 * 1024,
                 max_chunk_age_s: float = 1.0, mission: Mapping[str, Any] | None = None,
                 compression: str = "zstd", zstd_level: int = 1, fsync: bool = False,
                 autoflush: bool = True) -> None:
        if chunk_size <= 0 or max_chunk_age_s <= 0:
            raise BagError("chunk_size and max_chunk_age_s must be positive")
        if compression not in ("zstd", "lz4", ""):
            raise BagError(f"unsupported chunk compression {compression!r}")
        self.path = Path(path)
        self.chunk_size = int(chunk_size)
        self.max_chunk_age_s = float(max_chunk_age_s)
        self.compression = compression
        self._fsync = fsync
        if compression == "zstd":
            self._compress = zstandard.ZstdCompressor(level=zstd_level).compress
        elif compression == "lz4":
            self._compress = lz4.frame.compress
        else:
            self._compress = bytes
        try:
            self._f = open(self.path, "wb")
        except OSError as exc:
            raise BagError(f"cannot create bag {self.path}: {exc.strerror}") from None
        self._pos = 0
        self._lock = threading.RLock()
        self._closed = False
        self._schemas: dict[str, int] = {}
        self._schema_recs: list[bytes] = []
        self._channels: dict[str, _Channel] = {}
        self._channel_recs: list[bytes] = []
        # Chunk Index records go to the summary at close.  An hour of 100 vehicles at one chunk a
        # second is ~20 MB of them (one offset per channel per chunk), so past a few MB they wait
        # in an anonymous temporary file, not in memory: a long recording's RSS stays flat.
        self._chunk_index_spool = tempfile.SpooledTemporaryFile(max_size=CHUNK_INDEX_IN_MEMORY_BYTES)
        self._chunk_index_count = 0
        self._metadata_index_recs: list[bytes] = []
        self._message_count = 0
        self._start = _U64_MAX
        self._end = 0
        self._chunk = bytearray()
        self._chunk_start = _U64_MAX
        self._chunk_end = 0
        # per channel id: last sequence number and message count (arrays, so bulk writes are
        # vectorised); the open chunk's index as (channel, log time, offset) columns, scalar
        # writes in the arrays and bulk writes as numpy blocks, sorted into Message Index
        # records when the chunk is written
        self._seq = np.zeros(64, np.int64)
        self._count = np.zeros(64, np.int64)
        self._ix_c, self._ix_t, self._ix_o = array("Q"), array("Q"), array("Q")
        self._ix_blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._chunk_opened = 0.0
        self._busy = False
        self._deferred: Any = None
        self.bytes_in = 0
        self._emit(R.MAGIC + R.header("ros2", LIBRARY))
        self._f.flush()
        if mission is not None:
            self.write_mission(mission)
        self._timer: threading.Thread | None = None
        if autoflush:
            self._timer = threading.Thread(target=self._autoflush_loop, name="BagWriter-autoflush", daemon=True)
            self._timer.start()

    # ---------------------------------------------------------------- helpers
    def _emit(self, data: bytes) -> int:
        off = self._pos
        self._f.write(data)
        self._pos += len(data)
        return off

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag {self.path} is already closed")

    def _autoflush_loop(self) -> None:
        period = min(0.25, self.max_chunk_age_s / 4)
        while not self._closed:
            time.sleep(period)
            with self._lock:
                if self._closed or self._busy:
                    continue
                if self._chunk and time.monotonic() - self._chunk_opened >= self.max_chunk_age_s:
                    self._flush_chunk()

    # ---------------------------------------------------------------- topics
    def add_topic(self, topic: str, msgtype: str, qos_yaml: str | Any | None = None,
                  type_hash_override: str | None = None, definition_override: str | None = None) -> int:
        """Register ``topic`` of ``msgtype`` (``pkg/msg/Type``); return its channel id.

        ``qos_yaml``: rosbag2's ``offered_qos_profiles`` YAML string, an ``rclpy.qos.QoSProfile``, or
        None for reliable/volatile/keep_last(10). Re-adding a topic with the same type returns the
        existing id.
        """
        with self._lock:
            self._check_open()
            msgtype = normalize_type(msgtype)
            if topic in self._channels:
                ch = self._channels[topic]
                if ch.msgtype != msgtype:
                    raise BagError(f"topic {topic} already has type {ch.msgtype}, not {msgtype}")
                return ch.cid
            if not topic.startswith("/"):
                raise BagError(f"topic {topic!r} must be absolute (start with '/')")
            if qos_yaml is None:
                qos = default_qos_yaml()
            elif isinstance(qos_yaml, str):
                check_qos_yaml(qos_yaml)
                qos = qos_yaml
            else:
                qos = dump_qos([qos_dict_from_profile(qos_yaml)])
            thash = type_hash_override or type_hash(msgtype)
            sid = self._schemas.get(msgtype)
            if sid is None:
                text = definition_override if definition_override is not None else message_definition(msgtype)
                sid = len(self._schemas) + 1
                rec = R.schema(sid, msgtype, "ros2msg", text.encode())
                self._schemas[msgtype] = sid
                self._schema_recs.append(rec)
                self._emit(rec)
            cid = len(self._channels) + 1
            if cid >= len(self._seq):
                self._seq = np.concatenate([self._seq, np.zeros(len(self._seq), np.int64)])
                self._count = np.concatenate([self._count, np.zeros(len(self._count), np.int64)])
            ch = _Channel(cid, topic, msgtype, qos, thash)
            rec = R.channel(cid, sid, topic, "cdr", {"offered_qos_profiles": qos, "topic_type_hash": thash})
            self._channels[topic] = ch
            self._channel_recs.append(rec)
            self._emit(rec)
            self._f.flush()
            return cid

    @property
    def topics(self) -> dict[str, str]:
        """topic -> msgtype of the registered topics."""
        return {t: c.msgtype for t, c in self._channels.items()}

    # ---------------------------------------------------------------- messages
    def write(self, topic: str, log_time_ns: int, msg: Any, publish_time_ns: int | None = None) -> None:
        """Serialise an rclpy message with rclpy's serializer and write it. Auto-adds unknown topics."""
        ch = self._channels.get(topic)
        if ch is None:
            self.add_topic(topic, msgtype_of(msg))
            ch = self._channels[topic]
        if ch.cls is None:
            ch.cls = get_message(ch.msgtype)
        if type(msg) is not ch.cls:
            raise BagError(f"topic {topic} has type {ch.msgtype}, got {type(msg).__module__}.{type(msg).__name__}")
        self.write_raw(topic, log_time_ns, _serialize(msg), publish_time_ns)

    def write_raw(self, topic: str, log_time_ns: int, cdr_bytes: bytes, publish_time_ns: int | None = None) -> None:
        """Write already-serialised CDR bytes at ``log_time_ns`` (publish time defaults to it)."""
        ch = self._channels.get(topic)
        if ch is None:
            raise BagError(f"unknown topic {topic}: call add_topic() first")
        with self._lock:
            if self._closed:
                raise BagError(f"bag {self.path} is already closed")
            self._busy = True
            try:
                t = int(log_time_ns)
                if t < 0:
                    raise BagError(f"negative log time {t} ns on {topic}")
                chunk = self._chunk
                if not chunk:
                    self._chunk_opened = time.monotonic()
                off = len(chunk)
                cid = ch.cid
                seq = (int(self._seq[cid]) + 1) & 0xFFFFFFFF
                self._seq[cid] = seq
                self._count[cid] += 1
                chunk += _MSG_HDR.pack(5, 22 + len(cdr_bytes), cid, seq, t,
                                       t if publish_time_ns is None else int(publish_time_ns))
                chunk += cdr_bytes
                self._ix_c.append(cid)
                self._ix_t.append(t)
                self._ix_o.append(off)
                if t < self._chunk_start:
                    self._chunk_start = t
                if t > self._chunk_end:
                    self._chunk_end = t
                self._message_count += 1
                if len(chunk) >= self.chunk_size or time.monotonic() - self._chunk_opened >= self.max_chunk_age_s:
                    self._flush_chunk()
            finally:
                self._busy = False
        if self._deferred is not None:
            self._run_deferred()

    def write_odometry_batch(self, topics: str | Sequence[str], log_time_ns: np.ndarray, position: np.ndarray,
                             heading: np.ndarray | None = None, velocity: np.ndarray | None = None,
                             orientation_xyzw: np.ndarray | None = None, angular_velocity: np.ndarray | None = None,
                             stamp_ns: np.ndarray | None = None, frame_id: str = "map",
                             child_frame_ids: str | Sequence[str] | None = None) -> int:
        """Write many nav_msgs/msg/Odometry messages at once (vectorised CDR, ~20x rclpy).

        ``topics``: one topic, or V topics sharing the time vector. Shapes: ``log_time_ns`` (N,) int ns;
        ``position`` (N,3) or (V,N,3) ENU m in ``frame_id``; ``heading`` (N,)/(V,N) compass rad
        (0 = north, clockwise; stored as an ENU yaw quaternion) or ``orientation_xyzw`` (...,4);
        ``velocity`` (...,3) m/s and ``angular_velocity`` (...,3) rad/s go to twist.twist as given.
        ``stamp_ns`` (header stamp) defaults to ``log_time_ns``. Messages are interleaved time-major
        (t0: v0..vV-1, t1: ...) within each group of child frame ids of one length (one CDR
        layout), group after group. Topics are added as needed. Returns the number of messages written.
        """
        single = isinstance(topics, str)
        tlist = [topics] if single else list(topics)
        v = len(tlist)
        t = np.asarray(log_time_ns, dtype=np.int64).reshape(-1)
        n = t.shape[0]
        if n == 0 or v == 0:
            return 0
        if np.any(t < 0):
            raise BagError("negative log time in odometry batch")

        def per_vehicle(a: np.ndarray | None, width: int | None) -> np.ndarray | None:
            if a is None:
                return None
            a = np.asarray(a, dtype=np.float64)
            shape = (n,) if width is None else (n, width)
            if single and a.shape == shape:
                a = a[None]
            if a.shape != (v,) + shape:
                raise BagError(f"odometry batch array has shape {a.shape}, expected {(v,) + shape}")
            return a

        pos = per_vehicle(position, 3)
        head = per_vehicle(heading, None)
        quat = per_vehicle(orientation_xyzw, 4)
        vel = per_vehicle(velocity, 3)
        ang = per_vehicle(angular_velocity, 3)
        if head is not None and quat is None:
            quat = compass_to_quaternion(head)
        stamp = t if stamp_ns is None else np.asarray(stamp_ns, dtype=np.int64).reshape(n)
        if child_frame_ids is None:
            cfs = [tp.strip("/").split("/")[0] + "/base_link" for tp in tlist]
        elif isinstance(child_frame_ids, str):
            cfs = [child_frame_ids] * v
        else:
            cfs = list(child_frame_ids)
        if len(cfs) != v:
            raise BagError(f"{len(cfs)} child frame ids for {v} odometry topics")
        if len(set(tlist)) != v:
            raise BagError("an odometry batch lists a topic twice")
        chans = []
        for tp in tlist:
            if tp not in self._channels:
                self.add_topic(tp, "nav_msgs/msg/Odometry")
            chans.append(self._channels[tp])
        for ch in chans:
            if ch.msgtype != "nav_msgs/msg/Odometry":
                raise BagError(f"topic {ch.topic} has type {ch.msgtype}, not nav_msgs/msg/Odometry")
        written = 0
        h = _MSG_DTYPE.itemsize
        for g in same_length_groups(cfs):  # one vectorised encode per child-frame-id length
            # encoded straight into the block's message slots: (time, vehicle, header + CDR)
            framed = np.empty((n, len(g), h + odometry_size(frame_id, cfs[g[0]])), dtype=np.uint8)
            encode_odometry_group(stamp, frame_id, [cfs[i] for i in g], pos[g], None if quat is None else quat[g],
                                  None if vel is None else vel[g], None if ang is None else ang[g],
                                  out=framed[:, :, h:].transpose(1, 0, 2))
            written += self._write_rows([chans[i] for i in g], t, None, framed=framed)
        return written

    def write_batch(self, topics: Sequence[str], log_time_ns: np.ndarray,
                    rows: Sequence[np.ndarray] | np.ndarray) -> int:
        """Write already-serialised messages of V registered topics sharing one time vector:
        ``rows[v]`` is a (N, S_v) uint8 array, row i the CDR of topic v's message at
        ``log_time_ns[i]`` (see the ``encode_*_batch`` functions), or ``rows`` is one (V, N, S)
        array (the ``encode_*_group`` functions).  Interleaved time-major, like
        :meth:`write_odometry_batch`.  Returns the number of messages written."""
        t = np.asarray(log_time_ns, dtype=np.int64).reshape(-1)
        if len(topics) != len(rows):
            raise BagError(f"{len(topics)} topics but {len(rows)} row blocks")
        if t.shape[0] == 0 or not topics:
            return 0
        if np.any(t < 0):
            raise BagError("negative log time in message batch")
        if len(set(topics)) != len(topics):
            raise BagError("a message batch lists a topic twice")
        if not isinstance(rows, np.ndarray):
            rows = [np.asarray(r) for r in rows]
        chans = []
        for tp, r in zip(topics, rows):
            ch = self._channels.get(tp)
            if ch is None:
                raise BagError(f"unknown topic {tp}: call add_topic() first")
            if r.dtype != np.uint8 or r.ndim != 2 or r.shape[0] != t.shape[0]:
                raise BagError(f"rows for {tp} must be ({t.shape[0]}, size) uint8, got {r.shape} {r.dtype}")
            chans.append(ch)
        return self._write_rows(chans, t, rows if isinstance(rows, np.ndarray) else list(rows))

    def channel_id(self, topic: str) -> int:
        """The channel id of a registered topic (for :meth:`write_fanout` with ids)."""
        ch = self._channels.get(topic)
        if ch is None:
            raise BagError(f"unknown topic {topic}: call add_topic() first")
        return ch.cid

    def write_fanout(self, topics: Sequence[str] | np.ndarray, log_time_ns: int, rows: np.ndarray) -> int:
        """One message on each of k registered topics at the same time: ``rows`` (k, S) uint8,
        row j the CDR for ``topics[j]`` (a broadcast received by k UAVs, k setpoints of one
        instant).  ``topics`` may also be an int array of channel ids (:meth:`channel_id`), which
        skips the k name lookups.  Returns k."""
        k = len(topics)
        rows = np.asarray(rows)
        if rows.dtype != np.uint8 or rows.ndim != 2 or rows.shape[0] != k:
            raise BagError(f"rows must be ({k}, size) uint8, got {rows.shape} {rows.dtype}")
        t = int(log_time_ns)
        if t < 0:
            raise BagError(f"negative log time {t} ns")
        if k == 0:
            return 0
        if isinstance(topics, np.ndarray):
            if not np.issubdtype(topics.dtype, np.integer):
                raise BagError(f"channel ids must be integers, got {topics.dtype}")
            cids = topics.astype(np.int64)
            if cids.min() < 1 or cids.max() > len(self._channels):
                raise BagError(f"channel ids must be 1..{len(self._channels)}")
        else:
            cids = np.array([self.channel_id(tp) for tp in topics], dtype=np.int64)
        if len(np.unique(cids)) != k:
            raise BagError("a fan-out lists a topic twice")
        hdr = np.empty(k, dtype=_MSG_DTYPE)
        hdr["op"] = 5
        hdr["len"] = 22 + rows.shape[1]
        hdr["cid"] = cids
        hdr["log"] = t
        hdr["pub"] = t
        width = _MSG_DTYPE.itemsize + rows.shape[1]
        with self._lock:
            self._check_open()
            self._busy = True
            try:
                seq = (self._seq[cids] + 1) & 0xFFFFFFFF
                self._seq[cids] = seq
                self._count[cids] += 1
                hdr["seq"] = seq.astype(np.uint32)
                block = np.concatenate([hdr.view(np.uint8).reshape(k, _MSG_DTYPE.itemsize), rows], axis=1)
                if not self._chunk:
                    self._chunk_opened = time.monotonic()
                base = len(self._chunk)
                self._chunk += block.data  # the buffer itself: one copy, not two
                self._ix_blocks.append((cids.astype(np.uint64), np.full(k, t, np.uint64),
                                        base + np.arange(k, dtype=np.uint64) * np.uint64(width)))
                self._chunk_start = min(self._chunk_start, t)
                self._chunk_end = max(self._chunk_end, t)
                self._message_count += k
                if len(self._chunk) >= self.chunk_size or time.monotonic() - self._chunk_opened >= self.max_chunk_age_s:
                    self._flush_chunk()
            finally:
                self._busy = False
        if self._deferred is not None:
            self._run_deferred()
        return k

    def _write_rows(self, chans: list[_Channel], t: np.ndarray, rows: list[np.ndarray] | np.ndarray | None,
                    framed: np.ndarray | None = None) -> int:
        """``rows``: V arrays (N, S_v), or one (V, N, S) array (one layout: fully vectorised); or
        ``framed`` (N, V, header + S) with the CDR already in place after each header slot."""
        n, v = t.shape[0], len(chans)
        if framed is not None:
            rows = framed
        # One (N, W) block: row i = time step i, the V message records side by side.  Headers
        # for every channel come from one structured array; the per-channel work left is two
        # slice copies and one index append, so a 1000-UAV block costs a few ms.
        if framed is not None:
            sizes = np.full(v, framed.shape[2] - _MSG_DTYPE.itemsize, np.int64)
        elif isinstance(rows, np.ndarray):
            sizes = np.full(v, rows.shape[2], np.int64)
        else:
            sizes = np.array([r.shape[1] for r in rows], dtype=np.int64)
        widths = _MSG_DTYPE.itemsize + sizes
        col = np.concatenate([[0], np.cumsum(widths)])
        width = int(col[-1])
        cids = np.array([ch.cid for ch in chans], dtype=np.int64)
        if len(np.unique(cids)) != v:
            raise BagError("a message batch lists a topic twice")
        h = _MSG_DTYPE.itemsize
        co = col[:-1].astype(np.uint64)
        with self._lock:  # held from the sequence numbers on: a concurrent write_raw must not reuse one
            self._check_open()
            self._busy = True
            try:
                hdr = np.empty((n, v), dtype=_MSG_DTYPE)
                hdr["op"] = 5
                hdr["len"] = (22 + sizes)[None, :]
                hdr["cid"] = cids[None, :]
                hdr["seq"] = ((self._seq[cids][None, :] + 1 + np.arange(n, dtype=np.int64)[:, None])
                              & 0xFFFFFFFF).astype(np.uint32)
                hdr["log"] = t[:, None]
                hdr["pub"] = t[:, None]
                hb = hdr.view(np.uint8).reshape(n, v, h)
                if framed is not None:
                    framed[:, :, :h] = hb
                    block = framed.reshape(n, width)
                elif isinstance(rows, np.ndarray):
                    block = np.concatenate([hb, rows.transpose(1, 0, 2)], axis=2).reshape(n, width)
                else:
                    block = np.empty((n, width), dtype=np.uint8)
                    for j in range(v):
                        c = int(col[j])
                        block[:, c:c + h] = hb[:, j]
                        block[:, c + h:c + h + int(sizes[j])] = rows[j]
                del hdr, hb
                row = 0
                while row < n:
                    room = max(1, (self.chunk_size - len(self._chunk)) // width)
                    stop = min(n, row + room)
                    if not self._chunk:
                        self._chunk_opened = time.monotonic()
                    base = len(self._chunk)
                    self._chunk += block[row:stop].data
                    ts = t[row:stop]
                    m = stop - row
                    offs = (np.arange(m, dtype=np.uint64) * np.uint64(width) + np.uint64(base))[:, None] + co[None, :]
                    self._ix_blocks.append((np.broadcast_to(cids.astype(np.uint64), (m, v)).ravel(),
                                            np.repeat(ts.astype(np.uint64), v), offs.ravel()))
                    last = int(ts.max())
                    self._chunk_start = min(self._chunk_start, int(ts.min()))
                    self._chunk_end = max(self._chunk_end, last)
                    self._message_count += m * v
                    row = stop
                    if len(self._chunk) + width > self.chunk_size or \
                            time.monotonic() - self._chunk_opened >= self.max_chunk_age_s:
                        self._flush_chunk()
                self._seq[cids] = (self._seq[cids] + n) & 0xFFFFFFFF
                self._count[cids] += n
            finally:
                self._busy = False
        if self._deferred is not None:
            self._run_deferred()
        return n * v

    def _flush_chunk(self) -> None:
        """Compress and write the pending chunk and its message indexes; flush to the OS."""
        if not self._chunk:
            return
        raw = self._chunk
        comp = self._compress(raw)
        chunk_rec = R.chunk(self._chunk_start, self._chunk_end, raw, self.compression, comp)
        chunk_off = self._emit(chunk_rec)
        mi_start = self._pos
        mi_offsets = {}
        # Message Index records, one per channel in the chunk: the (channel, time, offset)
        # columns sorted by channel then time, cut into runs, one record per run
        cols = [(np.frombuffer(self._ix_c, np.uint64), np.frombuffer(self._ix_t, np.uint64),
                 np.frombuffer(self._ix_o, np.uint64))] + self._ix_blocks
        c = np.concatenate([x[0] for x in cols])
        tt = np.concatenate([x[1] for x in cols])
        oo = np.concatenate([x[2] for x in cols])
        order = np.lexsort((tt, c))
        c, ent = c[order], np.empty((len(order), 2), dtype="<u8")
        ent[:, 0], ent[:, 1] = tt[order], oo[order]
        cuts = np.flatnonzero(np.diff(c)) + 1
        starts = np.concatenate([[0], cuts]).tolist()
        stops = np.concatenate([cuts, [len(c)]]).tolist()
        flat = ent.tobytes()
        parts = []
        pos = self._pos
        for lo, hi, cid in zip(starts, stops, c[starts].tolist()):
            body = flat[16 * lo:16 * hi]
            mi_offsets[cid] = pos
            mi = R.message_index(cid, body)
            parts.append(mi)
            pos += len(mi)
        self._emit(b"".join(parts))
        self._chunk_index_spool.write(R.chunk_index(
            self._chunk_start, self._chunk_end, chunk_off, len(chunk_rec), mi_offsets, self._pos - mi_start,
            self.compression, len(comp), len(raw)))
        self._chunk_index_count += 1
        self._start = min(self._start, self._chunk_start)
        self._end = max(self._end, self._chunk_end)
        self.bytes_in += len(raw)
        self._chunk = bytearray()
        self._ix_c, self._ix_t, self._ix_o = array("Q"), array("Q"), array("Q")
        self._ix_blocks = []
        self._chunk_start, self._chunk_end = _U64_MAX, 0
        self._f.flush()
        if self._fsync:
            os.fsync(self._f.fileno())

    def flush(self) -> None:
        """Write the pending chunk now."""
        with self._lock:
            self._check_open()
            self._flush_chunk()

    # ---------------------------------------------------------------- metadata
    def write_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an mcap Metadata record (str -> str map) straight to the data section."""
        with self._lock:
            self._check_open()
            rec = R.metadata(name, {str(k): str(v) for k, v in data.items()})
            off = self._emit(rec)
            self._metadata_index_recs.append(R.metadata_index(off, len(rec), name))
            self._f.flush()

    def write_mission(self, mission: Mapping[str, Any]) -> None:
        """Store the experiment description as Metadata ``followme_mission`` (values JSON-encoded)."""
        self.write_metadata(MISSION_RECORD, encode_mission(mission))

    def _bag_metadata(self) -> dict[str, Any]:
        """rosbag2's BagMetadata (v9) as a dict, topics included (the reference for the YAML)."""
        meta = self._bag_metadata_head()
        meta["topics_with_message_count"] = [self._topic_entry(c) for c in self._channels.values()]
        return meta

    def _bag_metadata_head(self) -> dict[str, Any]:
        start = 0 if self._message_count == 0 else self._start
        duration = 0 if self._message_count == 0 else self._end - self._start
        return {
            "version": 9, "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration}, "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self._message_count, "topics_with_message_count": [],
            "compression_format": "", "compression_mode": "",
            "relative_file_paths": [self.path.name],
            "files": [{"path": self.path.name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration}, "message_count": self._message_count}],
            "custom_data": None, "ros_distro": ROS_DISTRO,
        }

    def _topic_entry(self, c: _Channel, name: str | None = None, count: int | None = None) -> dict[str, Any]:
        return {"topic_metadata": {
            "name": c.topic if name is None else name, "type": c.msgtype, "serialization_format": "cdr",
            "offered_qos_profiles": yaml.load(c.qos, Loader=SafeLoader) or [], "type_description_hash": c.hash},
            "message_count": int(self._count[c.cid]) if count is None else count}

    def _bag_metadata_yaml(self) -> str:
        """The BagMetadata YAML.  PyYAML's representer costs ~0.4 ms per topic (2.5 s for a
        1000-UAV bag), so each distinct (type, QoS, hash) entry is dumped once with placeholders
        and the names (as JSON strings, which are YAML double-quoted scalars) and counts filled in."""
        head = yaml.dump(self._bag_metadata_head(), Dumper=SafeDumper, default_flow_style=False, sort_keys=False)
        marker = "topics_with_message_count: []\n"
        if marker not in head or not self._channels:
            return yaml.dump(self._bag_metadata(), Dumper=SafeDumper, default_flow_style=False, sort_keys=False)
        name_ph, count_ph = "FOLLOWMETOPICNAMEPLACEHOLDER", 918273645546372819
        templates: dict[tuple[str, str, str], tuple[str, str]] = {}
        lines = []
        for c in self._channels.values():
            key = (c.msgtype, c.qos, c.hash)
            tpl = templates.get(key)
            if tpl is None:
                text = yaml.dump([self._topic_entry(c, name_ph, count_ph)], Dumper=SafeDumper,
                                 default_flow_style=False, sort_keys=False)
                if text.count(name_ph) != 1 or text.count(str(count_ph)) != 1:
                    return yaml.dump(self._bag_metadata(), Dumper=SafeDumper, default_flow_style=False,
                                     sort_keys=False)
                a, rest = text.split(name_ph)
                tpl = templates[key] = (a, rest)
            a, rest = tpl
            count = str(int(self._count[c.cid]))
            lines.append(a + json.dumps(c.topic, ensure_ascii=False) + rest.replace(str(count_ph), count))
        return head.replace(marker, "topics_with_message_count:\n" + "".join(lines), 1)

    # ---------------------------------------------------------------- close
    def close(self) -> None:
        """Flush the last chunk, write the rosbag2 metadata record, the summary and the footer."""
        with self._lock:
            if self._closed:
                return
            try:
                self._flush_chunk()
                meta_yaml = self._bag_metadata_yaml()
                rec = R.metadata("rosbag2", {"serialized_metadata": meta_yaml, "ROS_DISTRO": ROS_DISTRO})
                off = self._emit(rec)
                self._metadata_index_recs.append(R.metadata_index(off, len(rec), "rosbag2"))
                self._emit(R.data_end(0))
                summary_start = self._pos
                summary = bytearray()
                offsets = []
                counts = {c.cid: int(self._count[c.cid]) for c in self._channels.values()}
                groups = [
                    (R.OP_SCHEMA, self._schema_recs), (R.OP_CHANNEL, self._channel_recs),
                    (R.OP_STATISTICS, [R.statistics(
                        self._message_count, len(self._schema_recs), len(self._channel_recs), 0,
                        len(self._metadata_index_recs), self._chunk_index_count,
                        0 if self._message_count == 0 else self._start, self._end, counts)]),
                    (R.OP_CHUNK_INDEX, [self._chunk_index_bytes()]),
                    (R.OP_METADATA_INDEX, self._metadata_index_recs)]
                for op, recs in groups:
                    if not any(recs):
                        continue
                    g0 = len(summary)
                    for r in recs:
                        summary += r
                    offsets.append((op, summary_start + g0, len(summary) - g0))
                summary_offset_start = summary_start + len(summary)
                for op, g0, glen in offsets:
                    summary += R.summary_offset(op, g0, glen)
                self._emit(bytes(summary))
                self._emit(R.footer(summary_start, summary_offset_start, bytes(summary)))
                self._emit(R.MAGIC)
                self._f.flush()
            finally:
                self._closed = True
                self._f.close()
                self._chunk_index_spool.close()

    def _chunk_index_bytes(self) -> bytes:
        """Every Chunk Index record written so far, in order."""
        self._chunk_index_spool.seek(0)
        data = self._chunk_index_spool.read()
        self._chunk_index_spool.seek(0, os.SEEK_END)
        return data

    def _run_deferred(self) -> None:
        fn, self._deferred = self._deferred, None
        if fn is not None:
            fn()

    @property
    def closed(self) -> bool:
        """True after close()."""
        return self._closed

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._message_count

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            if not self._closed:
                self.close()
        except Exception:
            pass
