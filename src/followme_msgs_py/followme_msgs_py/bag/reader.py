"""BagReader: topics, counts, mission metadata, decoded messages and a vectorised Odometry path.

Times are integer nanoseconds (mcap log time) unless a field says seconds. Headings crossing this
interface are compass radians (0 = north, clockwise); ``yaw_enu`` is the ENU yaw (0 = east, CCW).
"""
from __future__ import annotations

import json
import os
import re
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
import zstandard
from mcap.reader import make_reader

from followme_core.headings import enu_yaw_to_compass, quaternion_to_enu_yaw

from . import _records as R
from ._scan import parse_chunk
from .errors import BagError
from .qos_yaml import SafeLoader
from .schemas import get_message
from .writer import MISSION_RECORD

_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4


@dataclass
class TopicInfo:
    """One topic of a bag: type, message count, QoS YAML and RIHS01 type hash."""

    topic: str
    msgtype: str
    count: int
    channel_id: int
    offered_qos_profiles: str = ""
    type_hash: str = ""


@dataclass
class OdometryArrays:
    """All nav_msgs/Odometry messages of one topic, sorted by log time.

    t_ns: log time (ns); stamp_ns: header stamp (ns); t: log time in s since the bag's first
    message; x, y, z: position (m, in ``frame_id``, ENU ``map`` by convention); qx..qw: orientation;
    yaw_enu: rad CCW from east; heading: compass rad (0 = north, clockwise, [0, 2pi));
    vx, vy, vz: twist.twist.linear (m/s); wz: twist.twist.angular.z (rad/s).
    """

    topic: str
    t_ns: np.ndarray
    stamp_ns: np.ndarray
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    qx: np.ndarray
    qy: np.ndarray
    qz: np.ndarray
    qw: np.ndarray
    yaw_enu: np.ndarray
    heading: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    vz: np.ndarray
    wz: np.ndarray
    frame_id: str = ""

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])


# field offsets (in doubles) inside the 85 trailing doubles of Odometry
_ODOM_FIELDS = [0, 1, 2, 3, 4, 5, 6, 43, 44, 45, 48]


def _u32_at(buf: np.ndarray, off: np.ndarray) -> np.ndarray:
    b = buf[off[:, None] + np.arange(4)]
    return b.copy().view("<u4").reshape(-1).astype(np.int64)


class BagReader:
    """Read a bag written by BagWriter, rosbag2 or any ros2-profile mcap with a summary."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        try:
            self._f = open(self.path, "rb")
        except OSError as exc:
            raise BagError(f"cannot open bag {self.path}: {exc.strerror}") from None
        try:
            self._open()
        except BagError:
            self._f.close()
            raise

    def _open(self) -> None:
        size = os.fstat(self._f.fileno()).st_size
        head = self._f.read(8)
        if head != R.MAGIC:
            raise BagError(f"{self.path} is not an mcap file (bad magic {head[:8]!r})")
        self._f.seek(max(0, size - 8))
        if size < 8 + _FOOTER_SIZE + 8 or self._f.read(8) != R.MAGIC:
            raise BagError(f"{self.path} is truncated (no footer: the writer did not close it); "
                           f"repair it with: followme bag recover {self.path} {_fixed_name(self.path)}")
        self._f.seek(size - 8 - _FOOTER_SIZE)
        foot = self._f.read(_FOOTER_SIZE)
        if foot[0] != R.OP_FOOTER:
            raise BagError(f"{self.path} is truncated or corrupt (no footer record)")
        try:
            self._reader = make_reader(self._f)
            self._summary = self._reader.get_summary()
            self._header = self._reader.get_header()
        except Exception as exc:  # mcap raises several unrelated types on corrupt input
            raise BagError(f"{self.path} is not a readable mcap file: {exc}") from None
        if self._summary is None:
            raise BagError(f"{self.path} has no summary section; repair it with: "
                           f"followme bag recover {self.path} {_fixed_name(self.path)}")
        stats = self._summary.statistics
        counts = stats.channel_message_counts if stats else {}
        self.topics: dict[str, TopicInfo] = {}
        for cid, ch in self._summary.channels.items():
            sch = self._summary.schemas.get(ch.schema_id)
            self.topics[ch.topic] = TopicInfo(
                ch.topic, sch.name if sch else "", int(counts.get(cid, 0)), cid,
                ch.metadata.get("offered_qos_profiles", ""), ch.metadata.get("topic_type_hash", ""))
        self.message_count = int(stats.message_count) if stats else 0
        self.start_ns = int(stats.message_start_time) if stats else 0
        self.end_ns = int(stats.message_end_time) if stats else 0
        self._meta_cache: dict[str, dict[str, str]] | None = None

    # ---------------------------------------------------------------- info
    @property
    def profile(self) -> str:
        """The mcap header profile (``ros2`` for rosbag2 files)."""
        return self._header.profile

    @property
    def duration_s(self) -> float:
        """Seconds between the first and last message."""
        return (self.end_ns - self.start_ns) / 1e9

    def metadata_records(self) -> dict[str, dict[str, str]]:
        """All Metadata records by name (the last one wins for repeated names)."""
        if self._meta_cache is None:
            out: dict[str, dict[str, str]] = {}
            try:
                for m in self._reader.iter_metadata():
                    out[m.name] = dict(m.metadata)
            except Exception as exc:
                raise BagError(f"{self.path}: cannot read metadata records: {exc}") from None
            self._meta_cache = out
        return self._meta_cache

    @property
    def has_mission(self) -> bool:
        """True when the bag holds a ``followme_mission`` record."""
        return MISSION_RECORD in self.metadata_records()

    @property
    def mission(self) -> dict[str, Any]:
        """The experiment description (``followme_mission`` record) decoded from JSON values."""
        rec = self.metadata_records().get(MISSION_RECORD)
        if rec is None:
            raise BagError(f"{self.path} has no '{MISSION_RECORD}' metadata record (not a followme bag?)")
        try:
            return {k: json.loads(v) for k, v in rec.items()}
        except ValueError as exc:
            raise BagError(f"{self.path}: mission record is not JSON: {exc}") from None

    @property
    def rosbag2_metadata(self) -> dict[str, Any]:
        """The BagMetadata stored by rosbag2 in the ``rosbag2`` record (parsed YAML)."""
        rec = self.metadata_records().get("rosbag2")
        if rec is None or "serialized_metadata" not in rec:
            raise BagError(f"{self.path} has no rosbag2 metadata record")
        return yaml.load(rec["serialized_metadata"], Loader=SafeLoader)

    # ---------------------------------------------------------------- messages
    def _select(self, topics: str | Iterable[str] | None) -> list[str] | None:
        if topics is None:
            return None
        if isinstance(topics, str):
            rx = re.compile(topics)
            return [t for t in self.topics if rx.fullmatch(t)]
        wanted = list(topics)
        unknown = [t for t in wanted if t not in self.topics]
        if unknown:
            raise BagError(f"{self.path} has no topic(s) {unknown}; it has {sorted(self.topics)}")
        return wanted

    def raw_messages(self, topics: str | Iterable[str] | None = None,
                     ordered: bool = True) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log_time_ns, cdr_bytes) in log-time order. ``topics``: regex string or list.
        ``ordered=False``: in file order instead (no merge of the chunks; much faster for a
        reader that sorts what it keeps)."""
        sel = self._select(topics)
        if sel is not None and not sel:
            return
        try:
            for _, ch, msg in self._reader.iter_messages(topics=sel, log_time_order=ordered):
                yield ch.topic, msg.log_time, msg.data
        except BagError:
            raise
        except Exception as exc:
            raise BagError(f"{self.path}: cannot read messages: {exc}") from None

    def messages(self, topics: str | Iterable[str] | None = None) -> Iterator[tuple[str, int, Any]]:
        """(topic, log_time_ns, rclpy message) decoded with rclpy's deserializer."""
        # lazy: rclpy only to make message objects; raw and array reads (analysis, checks) do without it
        from rclpy.serialization import deserialize_message

        classes: dict[str, Any] = {}
        for topic, t, data in self.raw_messages(topics):
            cls = classes.get(topic)
            if cls is None:
                cls = classes[topic] = get_message(self.topics[topic].msgtype)
            yield topic, t, deserialize_message(data, cls)

    # ---------------------------------------------------------------- fast odometry path
    def odometry_arrays(self, topic_regex: str = ".*") -> dict[str, OdometryArrays]:
        """Every nav_msgs/msg/Odometry message of the topics matching ``topic_regex`` as arrays.

        Vectorised: decompresses each chunk once and gathers the fields with numpy through the
        Message Index records; no per-message Python work.
        """
        rx = re.compile(topic_regex)
        chans = {ti.channel_id: ti.topic for ti in self.topics.values()
                 if ti.msgtype == "nav_msgs/msg/Odometry" and rx.fullmatch(ti.topic)}
        cols: dict[int, list[np.ndarray]] = {cid: [] for cid in chans}
        frame_ids: dict[int, str] = {}
        dctx = zstandard.ZstdDecompressor()
        for ci in self._summary.chunk_indexes:
            need = [cid for cid in ci.message_index_offsets if cid in chans]
            if not need:
                continue
            self._f.seek(ci.chunk_start_offset)
            rec = self._f.read(ci.chunk_length)
            try:
                raw = parse_chunk(memoryview(rec)[9:], dctx=dctx, verify_crc=False).raw
            except BagError as exc:
                raise BagError(f"{self.path}: chunk at {ci.chunk_start_offset}: {exc}") from None
            buf = np.frombuffer(raw, dtype=np.uint8)
            offs, labels = [], []
            for cid in need:
                self._f.seek(ci.message_index_offsets[cid])
                mi = self._f.read(15)
                if len(mi) < 15 or mi[0] != R.OP_MESSAGE_INDEX:
                    raise BagError(f"{self.path}: bad message index at {ci.message_index_offsets[cid]}")
                nbytes = struct.unpack_from("<I", mi, 11)[0]
                ent = np.frombuffer(self._f.read(nbytes), dtype="<u8").reshape(-1, 2)
                offs.append(ent[:, 1].astype(np.int64))
                labels.append(np.full(ent.shape[0], cid, dtype=np.int32))
            off = np.concatenate(offs)
            lab = np.concatenate(labels)
            if off.size == 0:
                continue
            log = buf[(off + 15)[:, None] + np.arange(8)].copy().view("<u8").reshape(-1).astype(np.int64)
            d0 = off + 31 + 4  # start of CDR body (after record header and encapsulation)
            if np.any(buf[off + 31 + 1] != 1):
                raise BagError(f"{self.path}: Odometry not little-endian CDR; use messages()")
            st = buf[d0[:, None] + np.arange(8)].copy().view("<i4").reshape(-1, 2).astype(np.int64)
            stamp = st[:, 0] * 1_000_000_000 + (st[:, 1] & 0xFFFFFFFF)
            l1 = _u32_at(buf, d0 + 8)
            a = (12 + l1 + 3) & ~3
            l2 = _u32_at(buf, d0 + a)
            dstart = (a + 4 + l2 + 7) & ~7
            idx = (d0 + dstart)[:, None, None] + (np.array(_ODOM_FIELDS) * 8)[None, :, None] + np.arange(8)
            vals = buf[idx].copy().view("<f8").reshape(off.size, len(_ODOM_FIELDS))
            for cid in need:
                m = lab == cid
                if cid not in frame_ids and m.any():
                    i0 = int(np.argmax(m))
                    s0 = int(d0[i0]) + 12
                    frame_ids[cid] = bytes(raw[s0:s0 + int(l1[i0]) - 1]).decode(errors="replace")
                cols[cid].append((log[m], stamp[m], vals[m]))
        out: dict[str, OdometryArrays] = {}
        for cid, topic in chans.items():
            parts = cols[cid]
            if parts:
                t_ns = np.concatenate([p[0] for p in parts])
                stamp_ns = np.concatenate([p[1] for p in parts])
                v = np.concatenate([p[2] for p in parts])
                order = np.argsort(t_ns, kind="stable")
                t_ns, stamp_ns, v = t_ns[order], stamp_ns[order], v[order]
            else:
                t_ns = stamp_ns = np.zeros(0, np.int64)
                v = np.zeros((0, len(_ODOM_FIELDS)))
            qx, qy, qz, qw = v[:, 3], v[:, 4], v[:, 5], v[:, 6]
            yaw = np.asarray(quaternion_to_enu_yaw(qx, qy, qz, qw))
            heading = np.asarray(enu_yaw_to_compass(yaw))
            out[topic] = OdometryArrays(
                topic, t_ns, stamp_ns, (t_ns - self.start_ns) / 1e9, v[:, 0], v[:, 1], v[:, 2], qx, qy, qz, qw,
                yaw, heading, v[:, 7], v[:, 8], v[:, 9], v[:, 10], frame_ids.get(cid, ""))
        return out

    # ---------------------------------------------------------------- lifecycle
    def close(self) -> None:
        """Close the file."""
        self._f.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _fixed_name(path: str | os.PathLike) -> str:
    """Where ``followme bag recover`` suggests writing the repaired copy of ``path``."""
    p = os.fspath(path)
    stem, ext = os.path.splitext(p)
    return f"{stem}.recovered{ext or '.mcap'}"
