"""Run inside :func:`netns.run_isolated`: DDS between network namespaces with the unicast profile.

Hosts a, b (the swarm: each other's peers) and c (an outsider on the same bridge, default DDS
configuration, multicast discovery).  A pinger on a publishes ``ping`` (seq, send time); a ponger
echoes it on ``pong``; the pinger measures the round trip.  Prints one JSON line:

* ``b``: discovery time (s: the pinger's participant starting, the ponger already up → its
  publisher matched with the ponger's subscription),
  round trips (s) between a and b;
* ``c``: pings received by an outsider on the same bridge with the default configuration
  (multicast discovery): 0 means the swarm sends no multicast and answers no one else;
* ``loopback``: the same measurement with both ends on one host (loopback, localhost discovery).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

PINGS = 200
PINGER = r'''
import rclpy, struct, sys, time
from std_msgs.msg import UInt8MultiArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
t0 = time.monotonic()
rclpy.init(); n = rclpy.create_node("pinger")
q = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
pub = n.create_publisher(UInt8MultiArray, "ping", q)
rtt = []
def pong(m):
    seq, t = struct.unpack("<Id", bytes(m.data)); rtt.append(time.perf_counter() - t)
n.create_subscription(UInt8MultiArray, "pong", pong, q)
while pub.get_subscription_count() < 1 and time.monotonic() - t0 < 20: rclpy.spin_once(n, timeout_sec=0.001)
print("DISC", time.monotonic() - t0, flush=True)
t_end = time.monotonic() + float(sys.argv[1]); k = 0; last = 0.0
while time.monotonic() < t_end and len(rtt) < PINGS:
    if time.monotonic() - last > 0.02:
        k += 1; last = time.monotonic()
        pub.publish(UInt8MultiArray(data=struct.pack("<Id", k, time.perf_counter())))
    rclpy.spin_once(n, timeout_sec=0.005)
print("RTT", ",".join(f"{x:.6f}" for x in rtt), flush=True)
'''.replace("PINGS", str(PINGS))
PONGER = r'''
import rclpy, sys, time
from std_msgs.msg import UInt8MultiArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
rclpy.init(); n = rclpy.create_node("ponger")
q = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
pub = n.create_publisher(UInt8MultiArray, "pong", q)
t0 = time.monotonic(); first = []
def ping(m):
    if not first: first.append(time.monotonic() - t0)
    pub.publish(m)
n.create_subscription(UInt8MultiArray, "ping", ping, q)
print("READY", flush=True)
t_end = t0 + float(sys.argv[1]); count = [0]
while time.monotonic() < t_end: rclpy.spin_once(n, timeout_sec=0.01)
print("FIRST", first[0] if first else -1, flush=True)
'''
LISTENER = r'''
import rclpy, sys, time
from std_msgs.msg import UInt8MultiArray
from rclpy.qos import QoSProfile, ReliabilityPolicy
rclpy.init(); n = rclpy.create_node("listener"); got = [0]
n.create_subscription(UInt8MultiArray, "ping", lambda m: got.__setitem__(0, got[0] + 1),
                      QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
t_end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < t_end: rclpy.spin_once(n, timeout_sec=0.05)
print("GOT", got[0], flush=True)
'''


def _env(extra: dict) -> dict:
    drop = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE")
    e = {k: v for k, v in os.environ.items() if k not in drop}
    e.update(extra)
    return e


def _run(prefix, code, secs, env):
    return subprocess.Popen(prefix + [sys.executable, "-c", code, str(secs)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)


def _value(p, key):
    out, _ = p.communicate(timeout=120)
    line = next((ln for ln in out.splitlines() if ln.startswith(key)), f"{key} ")
    return line.split(" ", 1)[1]


def _ready(p) -> None:
    for line in p.stdout:
        if line.startswith("READY"):
            return


def _pair(ponger_at, pinger_at, env_pong, env_ping, secs) -> dict:
    ponger = _run(ponger_at, PONGER, secs + 8.0, env_pong)
    _ready(ponger)
    pinger = _run(pinger_at, PINGER, secs, env_ping)
    out, _ = pinger.communicate(timeout=120)
    lines = dict(ln.split(" ", 1) for ln in out.splitlines() if " " in ln)
    ponger.kill()
    ponger.wait()
    return {"discovery_s": float(lines.get("DISC", "nan")),
            "rtt_s": [float(x) for x in lines.get("RTT", "").split(",") if x]}


def main() -> int:
    from netns import host_cmd, make_hosts, write_profiles

    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    hosts = make_hosts(["a", "b", "c"])
    swarm = {k: hosts[k] for k in ("a", "b")}
    envs = write_profiles(swarm, tempfile.mkdtemp(prefix="followme-dds-"), domain)
    secs = float(sys.argv[1]) if len(sys.argv) > 1 else 8.0
    outsider = _run(host_cmd("c"), LISTENER, secs + 8.0, _env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}))
    out = {"b": _pair(host_cmd("b"), host_cmd("a"), _env(envs["b"]), _env(envs["a"]), secs)}
    out["c"] = int(_value(outsider, "GOT"))
    # the same pair on one host, over loopback (discovery on localhost)
    local = _env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    out["loopback"] = _pair(host_cmd("a"), host_cmd("a"), local, local, secs)
    print("RESULT " + json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
