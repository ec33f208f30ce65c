"""Freshness of authentic messages: the sender's epoch, a sliding anti-replay window, the stamp's age.

A receiver keeps, per sender, the epoch (boot id) it follows, the highest sequence number seen
in it and a bitmap of the ``window`` numbers below (RFC 4303, section 3.4.3, on the uint32
sequence).  A message is admitted when

* its stamp is within ``max_age_s`` of the receiver's clock (either way: sender and receiver
  clocks are synchronised, by /clock in simulation, by GNSS or NTP on a real swarm);
* its epoch is the current one, or a new epoch whose stamp is newer than anything accepted from
  the old one: a restarted sender (new boot id, seq from 1) is followed at once, while frames
  replayed from an older boot are refused;
* its sequence number is newer than the highest, or inside the window and not seen yet.

Pure: no clock, no I/O; ``now`` and stamps are seconds on the shared clock.
"""
from __future__ import annotations

from dataclasses import dataclass, field

STALE, REPLAYED, OLD_EPOCH = "stale", "replayed", "old_epoch"
ADMISSION_REASONS = (STALE, REPLAYED, OLD_EPOCH)
DEFAULT_MAX_AGE_S = 2.0
DEFAULT_WINDOW = 64


@dataclass
class _Peer:
    epoch: int
    top: int
    bits: int          # bit k set: top - k already seen (bit 0 is top itself)
    last_stamp: float


@dataclass
class Admission:
    """Per-sender anti-replay state of one receiver.  ``counters``: refusals by reason, and
    ``restarts`` (epoch changes followed)."""

    max_age_s: float = DEFAULT_MAX_AGE_S
    window: int = DEFAULT_WINDOW
    counters: dict[str, int] = field(default_factory=lambda: dict.fromkeys((*ADMISSION_REASONS, "restarts"), 0))
    _peers: dict[int, _Peer] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for k in (*ADMISSION_REASONS, "restarts"):
            self.counters.setdefault(k, 0)
        if not self.max_age_s > 0:
            raise ValueError(f"max_age_s must be > 0, got {self.max_age_s}")
        if not 1 <= self.window <= 4096:
            raise ValueError(f"anti-replay window must be 1..4096, got {self.window}")

    def check(self, sender: int, seq: int, stamp: float, epoch: int, now: float) -> str | None:
        """None if admitted (and recorded), else the reason it is refused (and counted).  A
        restart followed (new epoch) is admitted and counted in ``restarts``."""
        reason = self._check(sender, seq, stamp, epoch, now)
        if reason is not None:
            self.counters[reason] += 1
        return reason

    def epoch_of(self, sender: int) -> int | None:
        p = self._peers.get(sender)
        return None if p is None else p.epoch

    def _check(self, sender: int, seq: int, stamp: float, epoch: int, now: float) -> str | None:
        if abs(now - stamp) > self.max_age_s:
            return STALE
        p = self._peers.get(sender)
        if p is None or epoch != p.epoch:
            if p is not None:
                if not stamp > p.last_stamp:
                    return OLD_EPOCH
                self.counters["restarts"] += 1
            self._peers[sender] = _Peer(epoch, seq, 1, stamp)
            return None
        ahead = (seq - p.top) & 0xFFFFFFFF
        if 0 < ahead < 0x80000000:
            p.bits = ((p.bits << ahead) | 1) & ((1 << self.window) - 1) if ahead < self.window else 1
            p.top = seq
        else:
            back = (p.top - seq) & 0xFFFFFFFF
            if back >= self.window or p.bits >> back & 1:
                return REPLAYED
            p.bits |= 1 << back
        if stamp > p.last_stamp:
            p.last_stamp = stamp
        return None

    def is_new_epoch(self, sender: int, epoch: int) -> bool:
        """Whether ``epoch`` differs from the one followed for ``sender`` (before :meth:`check`)."""
        p = self._peers.get(sender)
        return p is not None and p.epoch != epoch
