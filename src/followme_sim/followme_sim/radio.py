"""The radio medium: every transmission goes through followme_core's channel model.

Messages are held in flight until their delivery time (airtime + extra latency) and released by
:meth:`RadioMedium.deliver_due`.  Loss and delay are decided at send time, from the sender's and
each receiver's positions then.  Both the ROS sim node and the batch engine use this class.
"""
from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from followme_core.channel import ChannelModel, airtime_s


@dataclass
class LinkStats:
    """Per receiver: messages offered and delivered (all types); per sender: the air time its
    transmissions took (s, 802.11a frame time, once per transmission: a broadcast is one frame)."""

    offered: NDArray[np.int64]
    delivered: NDArray[np.int64]
    airtime_s: NDArray[np.float64]

    @property
    def lost(self) -> NDArray[np.int64]:
        return self.offered - self.delivered


@dataclass
class RadioMedium:
    """A broadcast medium between UAVs 0..n-1 (index = UAV id).

    ``send`` takes the frame bytes, the sender id, the receivers (default: everyone else) and the
    current positions (n, 3) ENU m; ``deliver_due(now)`` returns (receiver, sender, frame) whose
    delivery time has come, in time order.
    """

    channel: ChannelModel
    n: int
    _queue: list = field(default_factory=list)
    _counter: itertools.count = field(default_factory=itertools.count)
    stats: LinkStats = field(init=False)

    def __post_init__(self) -> None:
        self.stats = LinkStats(np.zeros(self.n, np.int64), np.zeros(self.n, np.int64), np.zeros(self.n))
        self._in_flight = 0

    def send(self, sender: int, frame: bytes, positions: NDArray[np.float64], now: float,
             receivers: NDArray[np.int64] | None = None) -> int:
        """Transmit ``frame``; returns how many receivers will get it."""
        if receivers is None:
            receivers = np.delete(np.arange(self.n), sender)
        receivers = np.asarray(receivers, dtype=np.int64)
        if receivers.size == 0:
            return 0
        self.stats.airtime_s[sender] += airtime_s(len(frame))
        if receivers.size == 1:  # the uplink: one receiver, plain floats (most messages of a set-up)
            rx = int(receivers[0])
            ok1, delay = self.channel.transmit_one(sender, positions[sender], rx, positions[rx], now, len(frame))
            self.stats.offered[rx] += 1
            if not ok1:
                return 0
            self.stats.delivered[rx] += 1
            heapq.heappush(self._queue, (now + delay, next(self._counter), np.array([rx]), sender, frame))
            self._in_flight += 1
            return 1
        out = self.channel.transmit(sender, positions[sender], receivers, positions[receivers], now, len(frame))
        self.stats.offered[receivers] += 1
        ok = receivers[out.delivered]
        self.stats.delivered[ok] += 1
        if ok.size == 0:
            return 0
        # one queue entry per distinct delivery time, holding every receiver due then (a
        # broadcast to 999 followers is one entry, not 999 heap operations)
        delays = out.delay_s[out.delivered]
        if ok.size == 1 or np.all(delays == delays[0]):
            heapq.heappush(self._queue, (now + float(delays[0]), next(self._counter), ok, sender, frame))
        else:  # per-receiver delays (no channel model has them yet): one entry per distinct delay
            for d in np.unique(delays).tolist():
                heapq.heappush(self._queue, (now + d, next(self._counter), ok[delays == d], sender, frame))
        self._in_flight += int(ok.size)
        return int(ok.size)

    def deliver_due_grouped(self, now: float) -> list[tuple[NDArray[np.int64], int, bytes]]:
        """Pop every message whose delivery time is ≤ ``now``, grouped: (receivers (k,), sender,
        frame), in delivery-time order, receivers ascending within a group."""
        out = []
        q = self._queue
        while q and q[0][0] <= now:
            _, _, rx, tx, frame = heapq.heappop(q)
            self._in_flight -= int(rx.size)
            out.append((rx, tx, frame))
        return out

    def deliver_due(self, now: float) -> list[tuple[int, int, bytes]]:
        """Pop every message whose delivery time is ≤ ``now``: (receiver, sender, frame)."""
        return [(rx, tx, frame) for group, tx, frame in self.deliver_due_grouped(now) for rx in group.tolist()]

    def next_delivery_time(self) -> float:
        """Delivery time (s) of the next message in flight, inf if none."""
        return self._queue[0][0] if self._queue else float("inf")

    @property
    def in_flight(self) -> int:
        """Messages (one per receiver) sent and not yet delivered."""
        return self._in_flight
