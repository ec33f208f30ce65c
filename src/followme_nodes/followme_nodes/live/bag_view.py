"""``followme view BAG``: a recorded flight replayed into the live view, paced by its log times."""
from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from followme_msgs_py.bag import BagReader

from .model import SwarmView
from .server import LiveServer

TOPICS = r"/uav[0-9]+/(odom|fm_state|protocol_tx|protocol_rx)"


def _mission_layout(reader: BagReader) -> tuple[int, dict[int, np.ndarray] | None]:
    """(master id, slave id -> offset) from the bag's mission record, where it has them."""
    if not reader.has_mission:
        return 0, None
    rec = reader.mission
    ids, offsets = rec.get("slave_ids"), rec.get("offsets")
    layout = None
    if isinstance(ids, list) and offsets is not None and len(ids) == len(offsets):
        layout = {int(u): np.asarray(o, float) for u, o in zip(ids, offsets)}
    return int(rec.get("master_id", 0)), layout


def view_bag(path: str, server: LiveServer, rate: float = 1.0, period_s: float = 0.1, loop: bool = False,
             stop: threading.Event | None = None, on_frame: Callable[[int], None] | None = None) -> int:
    """Feed ``path``'s messages to a :class:`SwarmView` in log-time order and send a frame every
    ``period_s`` of bag time, at ``rate`` times real time (0: as fast as possible); ``loop``: start
    again at the end (log times go on increasing).  Returns the number of frames sent.
    BagError (one line) for a bag that cannot be read."""
    stop = stop or threading.Event()
    step = int(period_s * 1e9)
    with BagReader(path) as reader:
        master, offsets = _mission_layout(reader)
        span = reader.end_ns - reader.start_ns + step
        sent, lap = 0, 0
        while not stop.is_set():
            view = SwarmView(master=master, offsets=offsets)
            shift = lap * span
            w0, t0 = time.monotonic(), reader.start_ns
            due = t0
            for topic, t_ns, data in reader.raw_messages(TOPICS):
                while t_ns >= due and not stop.is_set():
                    if view.pos:
                        if rate > 0:
                            delay = w0 + (due - t0) / 1e9 / rate - time.monotonic()
                            if delay > 0 and stop.wait(delay):
                                break
                        frame = view.frame()
                        frame.t_ns = due + shift  # stamped on the bag's time line
                        server.publish(frame)
                        sent += 1
                        if on_frame is not None:
                            on_frame(sent)
                    due += step
                if stop.is_set():
                    break
                view.feed(topic, t_ns, data)
            lap += 1
            if not loop:
                break
        return sent
