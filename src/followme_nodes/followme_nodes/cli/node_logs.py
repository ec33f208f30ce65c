"""Node log lines of an in-process flight go to a file, not to the console.

rclpy configures logging once per process, from the first live Context: :func:`to_files` opens
a Context (no node, hence no DDS participant) with ``--disable-stdout-logs`` and ``ROS_LOG_DIR``
set, and keeps it alive while the flight runs, so every node's INFO lines land in
``ROS_LOG_DIR/<executable>_<pid>_<ms>.log`` and the progress bar stays whole.  Child node
processes already write to their own log files.
"""
from __future__ import annotations

import contextlib
import os
import pathlib
from collections.abc import Iterator


@contextlib.contextmanager
def to_files(log_dir: str | os.PathLike[str]) -> Iterator[pathlib.Path]:
    """Within the block, rclpy node logs go to files in ``log_dir`` (created) and not to stderr."""
    # lazy: rclpy only when a ROS flight sets up its logging
    import rclpy

    folder = pathlib.Path(log_dir)
    folder.mkdir(parents=True, exist_ok=True)
    old = os.environ.get("ROS_LOG_DIR")
    os.environ["ROS_LOG_DIR"] = str(folder.resolve())
    ctx = rclpy.Context()
    rclpy.init(args=["--ros-args", "--disable-stdout-logs"], context=ctx)
    try:
        yield folder
    finally:
        ctx.try_shutdown()
        if old is None:
            os.environ.pop("ROS_LOG_DIR", None)
        else:
            os.environ["ROS_LOG_DIR"] = old


def this_process_log(log_dir: str | os.PathLike[str]) -> pathlib.Path | None:
    """The log file rclpy wrote for this process in ``log_dir`` (None if there is none)."""
    found = sorted(pathlib.Path(log_dir).glob(f"*_{os.getpid()}_*.log"))
    return found[-1] if found else None


def problems(path: pathlib.Path | None) -> int:
    """How many WARN / ERROR / FATAL lines the log file holds."""
    if path is None or not path.exists():
        return 0
    with open(path, errors="replace") as f:
        return sum(1 for line in f if "[WARN]" in line or "[ERROR]" in line or "[FATAL]" in line)
