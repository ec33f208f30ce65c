"""Which bridge state machine flies which autopilot: the one place that knows every back-end.

The base (:mod:`.common`) knows none of its subclasses; a new autopilot is one module and one
line in :data:`BRIDGES`.
"""
from __future__ import annotations

from .ardupilot import ArduPilotBridge
from .common import AUTOPILOTS, BridgeConfig, BridgeCore
from .px4 import Px4Bridge

BRIDGES: dict[str, type[BridgeCore]] = {"ardupilot": ArduPilotBridge, "px4": Px4Bridge}
assert set(BRIDGES) == set(AUTOPILOTS)


def make_core(cfg: BridgeConfig) -> BridgeCore:
    """The bridge state machine for ``cfg.autopilot``."""
    return BRIDGES[cfg.autopilot](cfg)


__all__ = ["BRIDGES", "make_core"]
