"""ArduCopter-like vectorised vehicle model for followme_sim.

ENU metres about the mission origin (x east, y north, z up); yaw is compass
radians (0 = north, clockwise), as MAVLink.
"""
from .model import SwarmModel
from .modes import Mode
from .params import FirmwareProfile, available_profiles, load_profile

__all__ = ["SwarmModel", "Mode", "FirmwareProfile", "load_profile", "available_profiles"]
