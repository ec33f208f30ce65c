"""Radio channel models: pure, seeded functions of the sender's and receivers' positions.

Both the ROS sim node and the batch engine call these, so a seed gives the same losses in both
regardless of the order in which messages are processed: every random draw is a counter-based
hash of (seed, sender, receiver, time bucket or message), not a stateful generator.

Models (distance d is 2-D, horizontal, metres):

* ``unrestricted``: nothing is lost.
* ``fixed_range``: delivered iff d ≤ range (default 800 m).
* ``wifi_5ghz``: ArduSim's 802.11a curve, p(d) = 5.335e-7·d² + 3.395e-5·d (clipped to [0, 1]).
  Each link's state is redrawn once per second: in second ⌊t⌋ the link (sender → receiver) is
  down with probability p(d), so losses come in one-second bursts as in ArduSim.

Every delivered message also costs an airtime delay of 20 µs + 4 µs·⌊(bytes + 61)/3⌋ (the
802.11a frame time ArduSim uses), plus any configured extra latency.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)


def _splitmix64(x: NDArray[np.uint64]) -> NDArray[np.uint64]:
    with np.errstate(over="ignore"):
        z = x + np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


_MASK = 0xFFFFFFFFFFFFFFFF


def _splitmix64_int(z: int) -> int:
    z = (z + 0x9E3779B97F4A7C15) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def hash_uniform(seed: int, *keys: ArrayLike) -> NDArray[np.float64] | float:
    """Deterministic uniforms in [0, 1) from a seed and integer keys (broadcast together).
    All-scalar keys return a float (the same value the array path gives), without numpy."""
    if all(isinstance(k, (int, np.integer)) for k in keys):
        h = _splitmix64_int(seed & _MASK)
        for k in keys:
            h = _splitmix64_int(h ^ (int(k) & _MASK))
        return (h >> 11) * (1.0 / 9007199254740992.0)
    arrays = np.broadcast_arrays(*[np.asarray(k).astype(np.int64).astype(np.uint64) for k in keys])
    h = _splitmix64(np.full(arrays[0].shape, np.uint64(seed & 0xFFFFFFFFFFFFFFFF), dtype=np.uint64))
    for a in arrays:
        with np.errstate(over="ignore"):
            h = _splitmix64(h ^ a)
    return (h >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


def wifi_5ghz_loss(distance_m: ArrayLike) -> NDArray[np.float64] | float:
    """ArduSim's 802.11a packet-loss probability at a horizontal distance (m).  A Python float
    in gives a float out (the uplink path, one receiver), with the same arithmetic."""
    if isinstance(distance_m, float):
        return min(max(5.335e-7 * distance_m * distance_m + 3.395e-5 * distance_m, 0.0), 1.0)
    d = np.asarray(distance_m, dtype=float)
    return np.clip(5.335e-7 * d * d + 3.395e-5 * d, 0.0, 1.0)


def airtime_s(n_bytes: ArrayLike) -> NDArray[np.float64] | float:
    """802.11a airtime (s) of a frame carrying ``n_bytes`` of payload: 20 µs + 4 µs·⌊(bytes+61)/3⌋.
    A Python int in gives a float out."""
    if isinstance(n_bytes, int):
        return 20e-6 + 4e-6 * ((n_bytes + 61) // 3)
    b = np.asarray(n_bytes, dtype=np.int64)
    return 20e-6 + 4e-6 * np.floor_divide(b + 61, 3)


@dataclass(frozen=True)
class Delivery:
    """Outcome of one transmission for k receivers: ``delivered`` (k,) bool, ``delay_s`` (k,)."""

    delivered: NDArray[np.bool_]
    delay_s: NDArray[np.float64]


@dataclass(frozen=True)
class ChannelModel:
    """A radio channel.  ``kind`` is ``unrestricted``, ``fixed_range`` or ``wifi_5ghz``;
    ``range_m`` applies to ``fixed_range``; ``extra_latency_s`` is added to every delivery."""

    kind: str = "unrestricted"
    range_m: float = 800.0
    extra_latency_s: float = 0.0
    seed: int = 0

    KINDS = ("unrestricted", "fixed_range", "wifi_5ghz")

    def __post_init__(self) -> None:
        if self.kind not in self.KINDS:
            raise ValueError(f"unknown loss model '{self.kind}' (choose {', '.join(self.KINDS)})")
        if not (np.isfinite(self.range_m) and self.range_m > 0):
            raise ValueError(f"radio range must be a positive number of metres, got {self.range_m}")
        if not (np.isfinite(self.extra_latency_s) and self.extra_latency_s >= 0):
            raise ValueError(f"extra latency must be ≥ 0 s, got {self.extra_latency_s}")

    def loss_probability(self, distance_m: ArrayLike) -> NDArray[np.float64]:
        """Probability (per second of link state) that a link of this length is down."""
        d = np.asarray(distance_m, dtype=float)
        if self.kind == "unrestricted":
            return np.zeros_like(d)
        if self.kind == "fixed_range":
            return (d > self.range_m).astype(float)
        return wifi_5ghz_loss(d)

    def transmit_one(self, sender_id: int, sender_pos: ArrayLike, receiver_id: int, receiver_pos: ArrayLike,
                     t: float, n_bytes: int) -> tuple[bool, float]:
        """:meth:`transmit` for one receiver, in plain floats: (delivered, delay s)."""
        d = math.hypot(float(receiver_pos[0]) - float(sender_pos[0]), float(receiver_pos[1]) - float(sender_pos[1]))
        if self.kind == "unrestricted":
            ok = True
        elif self.kind == "fixed_range":
            ok = d <= self.range_m
        else:
            ok = hash_uniform(self.seed, int(sender_id), int(receiver_id), math.floor(t)) >= wifi_5ghz_loss(d)
        return ok, airtime_s(int(n_bytes)) + self.extra_latency_s

    def transmit(self, sender_id: int, sender_pos: ArrayLike, receiver_ids: ArrayLike,
                 receiver_pos: ArrayLike, t: float, n_bytes: int) -> Delivery:
        """Deliver one message sent at time ``t`` (s) by ``sender_id`` at ``sender_pos`` (ENU m) to
        receivers (ids (k,), positions (k, 3) ENU m)."""
        rx = np.asarray(receiver_ids, dtype=np.int64).reshape(-1)
        rp = np.asarray(receiver_pos, dtype=float).reshape(-1, 3)
        sp = np.asarray(sender_pos, dtype=float).reshape(3)
        d = np.hypot(rp[:, 0] - sp[0], rp[:, 1] - sp[1])
        if self.kind == "unrestricted":
            ok = np.ones(len(rx), dtype=bool)
        elif self.kind == "fixed_range":
            ok = d <= self.range_m
        else:
            u = hash_uniform(self.seed, sender_id, rx, int(np.floor(t)))
            ok = u >= wifi_5ghz_loss(d)
        delay = np.full(len(rx), float(airtime_s(n_bytes)) + self.extra_latency_s)
        return Delivery(delivered=ok, delay_s=delay)
