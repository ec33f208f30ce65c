"""ArduCopter flight-mode numbers (as in MAVLink HEARTBEAT custom_mode)."""
from enum import IntEnum


class Mode(IntEnum):
    """ArduCopter custom_mode numbers for the modes the swarm model implements."""

    STABILIZE = 0
    ALT_HOLD = 2
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17


__all__ = ["Mode"]
