"""The recorder killed (SIGKILL) in the middle of a recording, then ``followme bag recover``: how
much of what it had been sent is lost.

A heartbeat (std_msgs/String carrying its wall send time, 100 Hz) is published in this process;
a recorder node process records it; at a random moment the recorder is SIGKILLed; the killed file
is recovered with the command line; loss = kill time − send time of the last heartbeat in the
recovered bag (wall s)."""
from __future__ import annotations

import os
import random
import subprocess
import sys
import threading
import time

TOPIC = "/followme_test/beat"


def _followme(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "import sys; from followme_nodes.cli import main; sys.exit(main())",
                           *args], capture_output=True, text=True, timeout=120)


class Heartbeat:
    """A 100 Hz publisher of its wall time, in a thread of this process; :meth:`on` moves it to a
    fresh topic (a killed recorder's subscription lingers in the graph until its lease ends)."""

    def __init__(self) -> None:
        import rclpy
        from std_msgs.msg import String

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("heartbeat", context=self.ctx)
        self._msg = String
        self.pub = self.on(TOPIC)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.pub.publish(self._msg(data=repr(time.time())))
            time.sleep(0.01)

    def on(self, topic: str):
        self.pub = self.node.create_publisher(self._msg, topic, 100)
        return self.pub

    def subscribers(self) -> int:
        return self.pub.get_subscription_count()

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.node.destroy_node()
        self.ctx.try_shutdown()


def kill_and_recover(beat: Heartbeat, folder: str, rng: random.Random, k: int) -> dict:
    """One recording killed a random 0..4 s after its first chunk reached the disk; the loss and
    what was recovered."""
    from followme_msgs_py.bag import BagReader

    bag, fixed = os.path.join(folder, f"killed{k}.mcap"), os.path.join(folder, f"recovered{k}.mcap")
    topic = f"{TOPIC}{k}"
    beat.on(topic)
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    proc = subprocess.Popen([sys.executable, "-m", "followme_nodes.recorder_node", "--ros-args", "-p", f"bag:={bag}",
                             "-p", f"topics:=['{topic}:std_msgs/msg/String']", "-p", "regex:=['']"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 30
    while beat.subscribers() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    # recording from its first chunk on the disk (before that, DDS may still be matching)
    size0 = os.path.getsize(bag) if os.path.exists(bag) else 0
    while (not os.path.exists(bag) or os.path.getsize(bag) <= max(size0, 0)) and time.monotonic() < deadline:
        time.sleep(0.005)
        if size0 == 0 and os.path.exists(bag):
            size0 = os.path.getsize(bag)
    recording = time.time()
    time.sleep(rng.uniform(0.0, 4.0))
    t_kill = time.time()
    proc.kill()  # SIGKILL: no handler runs, nothing is flushed
    proc.wait()
    r = _followme("bag", "recover", bag, fixed)
    if r.returncode != 0:
        return {"recovered": False, "error": r.stderr.strip()[-300:], "recorded_s": t_kill - recording}
    with BagReader(fixed) as reader:
        stamps = [float(d[8:8 + int.from_bytes(d[4:8], "little") - 1].decode())
                  for _t, _ts, d in reader.raw_messages([topic])] if topic in reader.topics else []
    last = max(stamps) if stamps else recording
    return {"recovered": True, "recorded_s": round(t_kill - recording, 3), "messages": len(stamps),
            "loss_s": round(t_kill - last, 3)}
