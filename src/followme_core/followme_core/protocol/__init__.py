"""FollowMe protocol state machines: pure event-in / action-out logic (no threads, no clocks)."""
from .admission import ADMISSION_REASONS, Admission
from .events import *  # noqa: F401,F403
from .master import MasterConfig, MasterMachine, MasterState
from .slave import FollowBatch, SlaveConfig, SlaveMachine, SlaveState, receive_coordinates, resend_setpoints

__all__ = ["MasterConfig", "MasterMachine", "MasterState", "SlaveConfig", "SlaveMachine", "SlaveState",
           "FollowBatch", "receive_coordinates", "resend_setpoints", "Admission", "ADMISSION_REASONS"]
