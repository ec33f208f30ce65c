"""A rogue node on the swarm's DDS domain: what an attacker within radio range can send.

It publishes straight onto every follower's ``protocol_rx`` (and the master's), which is what the
radio delivers: the strongest position an attacker on the medium has.  Modes:

* ``forge``: Land, TakeOff (another formation) and Coordinates (1 km away) in the public wire
  format, unsigned and signed with a wrong key, every ``period_s`` of sim time;
* ``replay``: genuine frames, sniffed live from the master's ``protocol_tx`` and sent again
  ``delays_s`` later, and frames of a recorded bag (``bag``) sent ``bag_delay_s`` after the sim
  time they were recorded at;
* ``flood``: ``rate_hz`` frames per second of wall time (random bytes, mutated genuine frames and
  forged ones), spread over the receivers.
"""
from __future__ import annotations

import random
import struct
import time
from collections import deque

from followme_core.messages import Coordinates, Hello, Land, TakeOff
from followme_msgs_py.auth import Signer, ephemeral_key
from followme_msgs_py.codec import encode


def forged_frames(n_uavs: int, seq: int, stamp: float) -> list[bytes]:
    """Forged master commands (and a forged slave Hello), unsigned and with a wrong key."""
    ids = tuple(range(1, n_uavs))
    msgs = [Land(sender=0, seq=seq, stamp=stamp),
            TakeOff(sender=0, seq=seq + 1, stamp=stamp, origin_lat_deg=0.0, origin_lon_deg=0.0, position=(0, 0, 0),
                    heading=1.0, formation=0, distance=500.0, altitude=60.0, slave_ids=ids),
            Coordinates(sender=0, seq=seq + 2, stamp=stamp, position=(1000.0, 1000.0, 20.0), heading=2.0),
            Hello(sender=77, seq=seq + 3, stamp=stamp, position=(5.0, 5.0, 0.0))]
    wrong = Signer(ephemeral_key())
    return [encode(m) for m in msgs] + [wrong.encode(m) for m in msgs]


def make_rogue(ctx, n_uavs: int, mode: str, *, period_s: float = 0.2, delays_s=(0.3, 3.0), bag=None,
               bag_delay_s: float = 1.5, rate_hz: float = 1.0e4, stats: dict | None = None):
    """The rogue node (for ``run_ros(probe=...)``); ``stats`` gets ``sent`` (frames published)."""
    import rclpy
    from rclpy.clock import Clock, ClockType
    from std_msgs.msg import UInt8MultiArray

    from followme_msgs_py import qos, topics
    from followme_msgs_py.bag.cdr import encode_uint8_multiarray
    from followme_msgs_py.carrier import carrier_payload

    node = rclpy.create_node("rogue", context=ctx)
    stats = {} if stats is None else stats
    stats.setdefault("sent", 0)
    pubs = [node.create_publisher(UInt8MultiArray, topics.uav_topic(i, topics.PROTOCOL_RX), qos.PROTOCOL_QOS)
            for i in range(n_uavs)]
    sim = {"t": 0.0}
    rng = random.Random(1234)

    def on_clock(data: bytes) -> None:
        sec, nsec = struct.unpack_from("<iI", data, 4)
        sim["t"] = sec + nsec * 1e-9

    node.create_subscription(__import__("rosgraph_msgs.msg", fromlist=["Clock"]).Clock, topics.CLOCK, on_clock,
                             qos.CLOCK_QOS, raw=True)

    def send(frame: bytes, receivers=None) -> None:
        data = encode_uint8_multiarray(frame)
        for i in (range(1, n_uavs) if receivers is None else receivers):
            pubs[i].publish(data)
            stats["sent"] += 1

    steady = Clock(clock_type=ClockType.STEADY_TIME)
    if mode == "forge":
        state = {"next": 0.0, "seq": 1_000_000}

        def forge() -> None:
            t = sim["t"]
            if t < state["next"]:
                return
            state["next"] = t + period_s
            frames = forged_frames(n_uavs, state["seq"], max(t, 0.0))
            state["seq"] += 4
            for f in frames:
                send(f)
                send(f, [0])

        node.create_timer(0.005, forge, clock=steady)
    elif mode == "replay":
        pending: deque = deque()  # (due sim time, frame), in due order per source
        recorded: list[tuple[float, bytes]] = []
        if bag is not None:
            from followme_msgs_py.bag import BagReader

            with BagReader(bag) as r:
                recorded = [(t * 1e-9 + bag_delay_s, carrier_payload(d))
                            for _tp, t, d in r.raw_messages(["/uav0/protocol_tx"])]
        cursor = {"k": 0}

        def sniff(data: bytes) -> None:
            frame = carrier_payload(data)
            for d in delays_s:
                pending.append((sim["t"] + d, frame))

        node.create_subscription(UInt8MultiArray, topics.uav_topic(0, topics.PROTOCOL_TX), sniff,
                                 qos.PROTOCOL_QOS, raw=True)

        def replay() -> None:
            t = sim["t"]
            keep = deque()
            while pending:
                due, f = pending.popleft()
                if due <= t:
                    send(f)
                else:
                    keep.append((due, f))
            pending.extend(keep)
            while cursor["k"] < len(recorded) and recorded[cursor["k"]][0] <= t:
                send(recorded[cursor["k"]][1])
                cursor["k"] += 1

        node.create_timer(0.005, replay, clock=steady)
    elif mode == "flood":
        genuine = encode(Coordinates(sender=0, seq=1, stamp=1.0, position=(1.0, 2.0, 3.0), heading=0.5))
        pool = forged_frames(n_uavs, 5_000_000, 1.0)
        tick_s = 0.01
        state = {"last": time.monotonic(), "carry": 0.0, "k": 0}

        def junk() -> bytes:
            c = rng.random()
            if c < 0.3:
                return rng.randbytes(rng.randint(0, 80))
            if c < 0.7:
                b = bytearray(genuine)
                b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
                return bytes(b)
            return pool[rng.randrange(len(pool))]

        def flood() -> None:
            now = time.monotonic()
            state["carry"] += (now - state["last"]) * rate_hz
            state["last"] = now
            k = int(state["carry"])
            state["carry"] -= k
            for _ in range(min(k, int(2 * rate_hz * tick_s))):  # a stalled timer does not make up a backlog
                state["k"] = state["k"] % (n_uavs - 1) + 1
                send(junk(), [state["k"]])
            if k:
                stats.setdefault("first_s", now)
                stats["last_s"] = now

        node.create_timer(tick_s, flood, clock=steady)
    else:
        raise ValueError(f"unknown rogue mode {mode}")
    return node
