"""What the live view shows, built from the swarm's own messages (the same from a running flight
and from a bag): :class:`SwarmView` takes raw CDR messages and gives :class:`Frame` snapshots.

Inputs (per vehicle ``/uav{id}/``): ``odom`` (pose, local ENU ``map``, compass heading),
``fm_state`` (protocol state), the master's ``protocol_tx`` (TakeOff: formation and slave order;
Coordinates: where the slots are) and each slave's ``protocol_rx`` (which Coordinates it heard).

* slots: the master's last Coordinates (position, compass heading) plus each slave's body-frame
  offset rotated by that heading (the paper's equation 1), at the Coordinates' altitude;
* error vector of a slave: its slot minus its position (ENU m);
* link loss: the share of the master's Coordinates a slave did not hear, over the last
  ``loss_window_s`` (those sent at least ``rx_grace_s`` ago, so one still in flight is not lost)
  and over the whole flight;
* σ and ε at this instant (:func:`followme_core.metrics.formation_errors` on one sample, from the
  current odometry), mean and max over the slaves.
"""
from __future__ import annotations

import struct
from bisect import bisect_left, bisect_right
from dataclasses import dataclass, field

import numpy as np

from followme_core.formations import FormationError, make_formation
from followme_core.headings import body_to_map
from followme_core.messages import Coordinates, TakeOff
from followme_core.metrics import formation_errors
from followme_msgs_py.bag.cdr import decode_string
from followme_msgs_py.carrier import carrier_payload
from followme_msgs_py.codec import decode
from followme_msgs_py.vehicle_io import parse_odometry_cdr


@dataclass
class Link:
    """The master → slave radio link: Coordinates loss (0..1, NaN before any was sent)."""

    uav: int
    loss_recent: float
    loss_total: float
    heard: int
    sent: int


@dataclass
class Frame:
    """One snapshot.  ``t_ns`` the time base of the source (sim time for simulated flights);
    ``pos`` uav id -> ENU m; ``heading`` uav id -> compass rad; ``slots``/``errors`` slave id ->
    ENU m; ``sigma``/``epsilon`` slave id -> m."""

    t_ns: int
    master: int
    pos: dict[int, np.ndarray]
    heading: dict[int, float]
    states: dict[int, str]
    slots: dict[int, np.ndarray] = field(default_factory=dict)
    errors: dict[int, np.ndarray] = field(default_factory=dict)
    links: list[Link] = field(default_factory=list)
    sigma: dict[int, float] = field(default_factory=dict)
    epsilon: dict[int, float] = field(default_factory=dict)


class SwarmView:
    """Accumulates a swarm's messages; :meth:`frame` is the view at the newest time fed."""

    def __init__(self, master: int = 0, offsets: dict[int, np.ndarray] | None = None, loss_window_s: float = 10.0,
                 rx_grace_s: float = 0.5) -> None:
        """``offsets``: slave id -> body-frame offset (x right, y forward; m) until the master's
        TakeOff says otherwise (e.g. from a bag's mission record)."""
        self.master = master
        self.loss_window_ns = int(loss_window_s * 1e9)
        self.grace_ns = int(rx_grace_s * 1e9)
        self.t_ns = 0
        self.pos: dict[int, np.ndarray] = {}
        self.heading: dict[int, float] = {}
        self.states: dict[int, str] = {}
        self.takeoff: TakeOff | None = None
        self.offsets: dict[int, np.ndarray] = {u: np.asarray(o, float) for u, o in (offsets or {}).items()}
        self.coords: Coordinates | None = None
        self._sent_t: list[int] = []    # log times of the master's Coordinates, in order
        self._sent_seq: list[int] = []
        self._heard: dict[int, set[int]] = {}
        self.dropped = 0                # messages that did not decode

    # ------------------------------------------------------------------ input
    def feed(self, topic: str, t_ns: int, data: bytes) -> None:
        """One raw message of ``topic`` (absolute name) logged at ``t_ns``; unknown topics are ignored,
        malformed messages counted in :attr:`dropped`."""
        parts = topic.split("/")
        if len(parts) != 3 or not parts[1].startswith("uav") or not parts[1][3:].isdigit():
            return
        uid, name = int(parts[1][3:]), parts[2]
        self.t_ns = max(self.t_ns, int(t_ns))
        try:
            if name == "odom":
                o = parse_odometry_cdr(data)
                self.pos[uid], self.heading[uid] = o.position, float(o.heading)
            elif name == "fm_state":
                text = decode_string(data)
                if text is None:
                    raise ValueError("not a String")
                self.states[uid] = text
            elif name == "protocol_tx" and uid == self.master:
                self._on_master_frame(int(t_ns), decode(carrier_payload(data)))
            elif name == "protocol_rx" and uid != self.master:
                msg = decode(carrier_payload(data))
                if isinstance(msg, Coordinates) and msg.sender == self.master:
                    self._heard.setdefault(uid, set()).add(msg.seq)
        except (ValueError, IndexError, struct.error):
            self.dropped += 1

    def _on_master_frame(self, t_ns: int, msg) -> None:
        if isinstance(msg, TakeOff) and msg != self.takeoff:
            try:
                custom = np.asarray(msg.custom_offsets, float) if msg.custom_offsets else None
                form = make_formation(msg.formation, len(msg.slave_ids), msg.distance, custom_offsets=custom)
            except FormationError:
                self.dropped += 1
                return
            self.takeoff = msg
            self.offsets = {uid: np.asarray(o, float) for uid, o in zip(msg.slave_ids, form.offsets)}
        elif isinstance(msg, Coordinates):
            self.coords = msg
            self._sent_t.append(t_ns)
            self._sent_seq.append(msg.seq)

    # ------------------------------------------------------------------ output
    def _loss(self, uid: int, t_from: int, t_to: int) -> tuple[float, int, int]:
        a, b = bisect_left(self._sent_t, t_from), bisect_right(self._sent_t, t_to)
        sent = self._sent_seq[a:b]
        if not sent:
            return float("nan"), 0, 0
        heard = self._heard.get(uid, set())
        got = sum(1 for s in sent if s in heard)
        return 1.0 - got / len(sent), got, len(sent)

    def frame(self) -> Frame:
        """The view now: poses, states, slots, error vectors, links and σ/ε."""
        f = Frame(self.t_ns, self.master, dict(self.pos), dict(self.heading), dict(self.states))
        slaves = [u for u in self.offsets if u in self.pos]
        if self.coords is not None and slaves:
            c = self.coords
            delta = body_to_map(np.stack([self.offsets[u] for u in slaves]), c.heading)
            for u, d in zip(slaves, delta):
                f.slots[u] = np.array([c.position[0] + d[0], c.position[1] + d[1], c.position[2]])
                f.errors[u] = f.slots[u] - self.pos[u]
        upto = self.t_ns - self.grace_ns
        for u in self.offsets:
            recent, _, _ = self._loss(u, upto - self.loss_window_ns, upto)
            total, heard, sent = self._loss(u, -(2**62), upto)
            f.links.append(Link(u, recent, total, heard, sent))
        if self.master in self.pos and slaves:
            m = self.pos[self.master]
            err = formation_errors(m[None, :2], np.array([self.heading[self.master]]),
                                   np.stack([self.pos[u][:2] for u in slaves])[None],
                                   np.stack([self.offsets[u] for u in slaves]))
            f.sigma = {u: float(v) for u, v in zip(slaves, err.sigma[0])}
            f.epsilon = {u: float(v) for u, v in zip(slaves, err.epsilon[0])}
        return f
