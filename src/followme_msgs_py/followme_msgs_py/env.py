"""Process environment rules shared by every followme entry point."""
from __future__ import annotations

import os

REMOTE_OPT_IN = "FOLLOWME_ALLOW_REMOTE_DDS"


def ensure_localhost_discovery(environ: dict | None = None) -> None:
    """Keep DDS discovery on loopback unless the user opted out with FOLLOWME_ALLOW_REMOTE_DDS=1.

    Must run before rclpy.init(): the RMW reads the variable when a context starts.  Child
    processes inherit it.
    """
    env = os.environ if environ is None else environ
    if env.get(REMOTE_OPT_IN) != "1":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
