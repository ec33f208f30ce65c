"""Bag I/O: mcap files written exactly as rosbag2 (Jazzy) writes them, read back fast.

Public API: BagWriter, BagReader, BagError, check_rosbag2_compat, recover, install_signal_close,
plus schema helpers (message_definition, type_hash) and hand-written CDR encoders (cdr module).
Times are integer nanoseconds; positions ENU metres in frame ``map``; headings compass radians
(0 = north, clockwise).
"""
from .checker import check_rosbag2_compat
from .errors import BagError
from .reader import BagReader, OdometryArrays, TopicInfo
from .recover import recover
from .schemas import get_message, message_definition, type_hash
from .signals import install_signal_close
from .writer import MISSION_RECORD, BagWriter

__all__ = ["BagError", "BagWriter", "BagReader", "OdometryArrays", "TopicInfo", "MISSION_RECORD",
           "check_rosbag2_compat", "recover", "install_signal_close", "message_definition", "type_hash",
           "get_message"]
