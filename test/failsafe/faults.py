"""Faults injected into whole flights of either engine, at the places a real failure acts.

* :func:`radio_fault`: the radio medium (:meth:`followme_sim.world.World.transmit`, which both
  engines call for every frame) drops frames: a cut from a time on, or a loss rate per frame and
  receiver (seeded, the same draws in both engines);
* :func:`dead_after`: a node's protocol process dies at a sim time: from then on it sends nothing
  and commands nothing (its vehicle keeps its last GUIDED target, as an autopilot does when its
  companion computer goes silent).
"""
from __future__ import annotations

import numpy as np

from followme_core.channel import hash_uniform


def radio_fault(monkeypatch, *, senders=(0,), cut_at: float | None = None, loss: float = 0.0, seed: int = 7) -> dict:
    """Drop frames of ``senders``: every one from ``cut_at`` (sim s) on, and before that each
    (frame, receiver) with probability ``loss``.  Returns counts {"sent", "dropped"}."""
    from followme_sim.world import World

    original = World.transmit
    stats = {"sent": 0, "dropped": 0}
    counter = {"k": 0}

    def transmit(self, sender, frame, receivers=None, now=None):
        if sender not in senders:
            return original(self, sender, frame, receivers, now)
        rx = (np.array([i for i in range(self.model.n) if i != sender]) if receivers is None
              else np.asarray(receivers).reshape(-1))
        stats["sent"] += rx.size
        if cut_at is not None and self.time >= cut_at:
            stats["dropped"] += rx.size
            return 0
        if loss > 0:
            counter["k"] += 1
            u = np.asarray(hash_uniform(seed, sender, rx, counter["k"])).reshape(-1)
            keep = rx[u >= loss]
            stats["dropped"] += rx.size - keep.size
            if keep.size == 0:
                return 0
            return original(self, sender, frame, keep, now)
        return original(self, sender, frame, receivers, now)

    monkeypatch.setattr(World, "transmit", transmit)
    return stats


def dead_after(monkeypatch, engine: str, uav: int, t_dead: float) -> None:
    """The protocol node of ``uav`` dies at sim time ``t_dead`` (s), in the batch or ROS engine."""
    if engine == "batch":
        from followme_sim.batch import BatchEngine

        original = BatchEngine._do

        def _do(self, u, actions, now):
            if u == uav and now >= t_dead:
                actions = []
            return original(self, u, actions, now)

        monkeypatch.setattr(BatchEngine, "_do", _do)
        if uav:  # a following slave's setpoints also come through the batched path
            from followme_core.control import SetpointBatch
            from followme_sim.world import World

            goto_many = World.goto_many

            def _goto_many(self, ids, batch):
                if self.time >= t_dead and uav in ids:
                    keep = np.asarray(ids) != uav
                    ids = np.asarray(ids)[keep]
                    batch = SetpointBatch(batch.position[keep], None if batch.yaw is None else batch.yaw[keep],
                                          None if batch.velocity is None else batch.velocity[keep])
                return goto_many(self, ids, batch)

            monkeypatch.setattr(World, "goto_many", _goto_many)
        return
    if uav == 0:
        from followme_nodes.master_node import MasterNode as Cls
    else:
        from followme_nodes.slave_node import SlaveUnit as Cls
    original_handle = Cls._handle

    def _handle(self, event):
        if getattr(self, "uav_id", 0) == uav and event.now >= t_dead:
            return
        return original_handle(self, event)

    monkeypatch.setattr(Cls, "_handle", _handle)


def operator_proceeds_on_report(monkeypatch, engine: str) -> list[tuple[float, tuple[int, ...]]]:
    """The operator's answer to the master's report of missing slaves: *proceed* (go on without
    them), at once.  Returns the reports, (sim time, slave ids), as they come."""
    from followme_core.protocol import MissingSlaves, OperatorProceed

    reports: list[tuple[float, tuple[int, ...]]] = []
    if engine == "batch":
        from followme_sim.batch import BatchEngine

        original = BatchEngine._do

        def _do(self, u, actions, now):
            original(self, u, actions, now)
            if u == 0 and any(isinstance(a, MissingSlaves) for a in actions):
                reports.extend((now, a.ids) for a in actions if isinstance(a, MissingSlaves))
                original(self, 0, self.master.handle(OperatorProceed(now)), now)

        monkeypatch.setattr(BatchEngine, "_do", _do)
        return reports
    from followme_nodes.master_node import MasterNode

    original_handle = MasterNode._handle

    def _handle(self, event):
        before = len(reports)
        actions = self.machine.handle(event)
        reports.extend((event.now, a.ids) for a in actions if isinstance(a, MissingSlaves))
        self.machine.handle = lambda _e, acts=actions: acts  # replay them through the node's dispatch
        try:
            original_handle(self, event)
        finally:
            del self.machine.handle
        if len(reports) > before:
            original_handle(self, OperatorProceed(now=event.now))

    monkeypatch.setattr(MasterNode, "_handle", _handle)
    return reports


def dies_before_joining(monkeypatch, uav: int) -> None:
    """Slave ``uav`` dies when the master's TakeOff reaches it: it said Hello, it never answers
    Ready (its state machine stops there, in either engine)."""
    from followme_core.messages import TakeOff
    from followme_core.protocol import Received, SlaveMachine

    original = SlaveMachine.handle
    dead = {"now": False}

    def handle(self, event):
        if self.config.uav_id == uav:
            if isinstance(event, Received) and isinstance(event.msg, TakeOff):
                dead["now"] = True
            if dead["now"]:
                return []
        return original(self, event)

    monkeypatch.setattr(SlaveMachine, "handle", handle)
