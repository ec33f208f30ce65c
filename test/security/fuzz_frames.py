"""Random and mutated protocol frames for robustness runs (seeded): what a hostile or broken
radio can deliver to a follower."""
from __future__ import annotations

import random

from followme_core.messages import Coordinates, Land, Ready, TakeOff
from followme_msgs_py.auth import Signer, SwarmKey, ephemeral_key
from followme_msgs_py.codec import encode


def genuine(key: SwarmKey, n: int = 64) -> list[bytes]:
    """Authentic frames of every type (the swarm's own key)."""
    s = Signer(key, epoch=1)
    out = []
    for k in range(n):
        stamp = float(k)
        out += [s.encode(Coordinates(sender=0, seq=4 * k + 1, stamp=stamp, position=(k, 2.0, 20.0), heading=0.5)),
                s.encode(Land(sender=0, seq=4 * k + 2, stamp=stamp)),
                s.encode(Ready(sender=3, seq=4 * k + 3, stamp=stamp, master=0)),
                s.encode(TakeOff(sender=0, seq=4 * k + 4, stamp=stamp, origin_lat_deg=39.0, origin_lon_deg=-0.5,
                                 formation=1, distance=50.0, slave_ids=(1, 2, 3, 7)))]
    return out


class FrameFuzzer:
    """``next()``: one frame: random bytes, a genuine frame mutated (bit flips, bytes replaced,
    truncated, extended, spliced), a well-formed frame unsigned or signed with a wrong key, or a
    genuine frame as it is (a replay)."""

    def __init__(self, key: SwarmKey, seed: int = 0) -> None:
        self.rng = random.Random(seed)
        self.pool = genuine(key)
        wrong = Signer(ephemeral_key(), epoch=2)
        self.foreign = [wrong.encode(Land(sender=0, seq=k, stamp=1.0)) for k in range(16)]
        self.unsigned = [encode(Coordinates(sender=0, seq=k, stamp=1.0)) for k in range(16)]

    def next(self) -> bytes:
        r, c = self.rng, self.rng.random()
        base = r.choice(self.pool)
        if c < 0.15:
            return r.randbytes(r.randint(0, 120))
        if c < 0.20:
            return b"FM\x01" + r.randbytes(r.randint(0, 80))
        b = bytearray(base)
        if c < 0.45:
            for _ in range(r.randint(1, 4)):
                b[r.randrange(len(b))] ^= 1 << r.randrange(8)
        elif c < 0.55:
            b[r.randrange(len(b))] = r.randrange(256)
        elif c < 0.65:
            del b[r.randrange(len(b)):]
        elif c < 0.72:
            b += r.randbytes(r.randint(1, 30))
        elif c < 0.78:
            other = r.choice(self.pool)
            k = r.randrange(min(len(b), len(other)))
            b = b[:k] + bytearray(other[k:])
        elif c < 0.86:
            return r.choice(self.foreign)
        elif c < 0.94:
            return r.choice(self.unsigned)
        else:
            return base
        return bytes(b)
