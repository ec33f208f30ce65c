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

    def transmit(self, sender, frame, receivers=None):
        if sender not in senders:
            return original(self, sender, frame, receivers)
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
            return original(self, sender, frame, keep)
        return original(self, sender, frame, receivers)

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
