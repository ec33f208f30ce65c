"""What both vehicle back-ends of a FollowMe flight share: the bag layout, the protocol nodes'
parameters and processes, the monitor of every UAV's state, the end of the spin, the teardown and
the σ/ε of the recorded flight.

The bring-up is one sequence of stages whichever vehicles fly: vehicles (simulated in
:mod:`.launch`, MAVLink autopilots in :mod:`.launch_mavlink`), radio medium and clock, recorder,
master and slaves, pilot; then the spin until every slave has landed, the teardown, and the
result.  Each back-end module owns its vehicle stage; everything after it is here.  Neither
back-end imports the other's names.
"""
from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from std_msgs.msg import String

from followme_core.formations import FormationKind, make_formation
from followme_core.messages import Coordinates, Land, Reform, TakeOff
from followme_core.metrics import flight_errors
from followme_msgs_py import qos, topics
from followme_msgs_py import topics as T
from followme_msgs_py.auth import load_key, write_key
from followme_msgs_py.bag import BagReader
from followme_msgs_py.bag.cdr import decode_string
from followme_msgs_py.carrier import carrier_payload
from followme_msgs_py.codec import DecodeError, decode
from followme_msgs_py.env import ensure_localhost_discovery
from followme_sim.mission import Mission

from .master_node import master_parameters
from .slave_node import slave_parameters


def bag_topics(n: int) -> list[str]:
    """The bag layout shared with the batch engine, as ``name:type`` specs."""

    out = []
    for i in range(n):
        names = [T.ODOM, T.FIX, T.FM_STATE, T.PROTOCOL_TX, T.PROTOCOL_RX] + ([T.SETPOINT] if i else [T.FORMATION])
        out += [f"{T.uav_topic(i, x)}:{T.TYPES[x]}" for x in names]
    out += [f"{x}:{T.TYPES[x]}" for x in (T.CLOCK, T.ORIGIN, T.TF, T.TF_STATIC)]
    return out


def master_params(mission: Mission) -> dict[str, Any]:
    """The master node's parameters for a mission (its MasterConfig fields, built by the Mission)."""
    return {**master_parameters(mission.master_fields()), "use_sim_time": True}


def slave_params(mission: Mission, uav_id: int) -> dict[str, Any]:
    """Follower ``uav_id``'s node parameters for a mission (built by the Mission)."""
    return {"uav_id": int(uav_id), **slave_parameters(mission.slave_fields()), "use_sim_time": True}


@dataclass
class Monitor:
    """Collects every UAV's fm_state and counters (works the same for in-process and child nodes)."""

    node: Any
    n: int
    states: dict[int, str] = field(default_factory=dict)
    counters: dict[int, dict] = field(default_factory=dict)
    state_times: dict[int, list] = field(default_factory=dict)

    def attach(self) -> None:
        for i in range(self.n):
            self.node.create_subscription(String, topics.uav_topic(i, topics.FM_STATE),
                                          lambda m, i=i: self._state(i, m.data), qos.ORIGIN_QOS)
            name = "master" if i == 0 else "slave"
            self.node.create_subscription(String, f"{topics.ns(i)}/{name}/counters",
                                          lambda m, i=i: self._counters(i, m.data), qos.ORIGIN_QOS)

    def watch(self, nodes: dict[int, Any]) -> None:
        """In-process nodes ({uav id: node}): read their machines' state and counters directly
        (:meth:`poll`) instead of 2 N subscriptions to their ``fm_state`` and ``~/counters``."""
        self._watched = nodes

    def poll(self, counters: bool = True) -> None:
        """Read the watched machines' states (and, with ``counters``, their counters)."""
        for i, nd in getattr(self, "_watched", {}).items():
            st = nd.machine.state.value
            if self.states.get(i) != st:
                self._state(i, st)
            if counters:
                c = nd.counters
                self.counters[i] = dict(c, state=st)

    def _state(self, i: int, s: str) -> None:
        self.states[i] = s
        self.state_times.setdefault(i, []).append(s)

    def _counters(self, i: int, text: str) -> None:
        try:
            self.counters[i] = json.loads(text)
        except ValueError:
            pass

    def all_landed(self) -> bool:
        return all(self.states.get(i) == "landed" for i in range(1, self.n))


def _ros_arg_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_ros_arg_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(float(v))
    return str(v)


def _spawn(module: str, ns: str, name: str, params: dict[str, Any], params_file: str | None,
           env: dict, log_dir: pathlib.Path, prefix: Sequence[str] = ()) -> subprocess.Popen:
    cmd = [*prefix, sys.executable, "-m", module, "--ros-args", "-r", f"__ns:={ns}", "-r", f"__node:={name}",
           "--disable-rosout-logs"]
    if params_file:
        cmd += ["--params-file", str(params_file)]
    for k, v in params.items():
        cmd += ["-p", f"{k}:={_ros_arg_value(v)}"]
    log = open(log_dir / f"{ns.strip('/')}_{name}.log", "wb")
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def link_params(log_dir: Any, key_file: str | os.PathLike | None = None, insecure: bool = False) -> dict[str, Any]:
    """The protocol nodes' link parameters for one flight: ``insecure``, or the swarm key file
    (``key_file``, checked now; default: an ephemeral key of this flight, written 0600 into
    ``log_dir``, a private temporary folder)."""

    if insecure:
        return {"insecure": True}
    if key_file:
        load_key(key_file)  # a bad key file: one error line before anything starts
        return {"key_file": str(key_file)}
    path = pathlib.Path(log_dir) / "swarm.key"
    write_key(path)
    return {"key_file": str(path)}


def spawn_protocol_nodes(mission: Mission, params_file: Any, log_dir: Any, link: dict[str, Any] | None = None,
                         host: Any = None) -> list:
    """Start the master and every slave node as processes of their own (DDS on loopback).
    ``link``: :func:`link_params` (default: an ephemeral key).  ``host(uav_id)`` → (command prefix,
    environment overrides): run each node on a host of its own (e.g. a network namespace)."""
    env = dict(os.environ)
    ensure_localhost_discovery(env)
    link = link_params(log_dir) if link is None else link
    children = []
    for i in range(mission.uavs):
        prefix, extra = host(i) if host is not None else ((), {})
        node_env = {**env, **extra}
        ensure_localhost_discovery(node_env)
        if i == 0:
            children.append(_spawn("followme_nodes.master_node", "/uav0", "master", {**master_params(mission), **link},
                                   params_file, node_env, log_dir, prefix))
        else:
            children.append(_spawn("followme_nodes.slave_node", f"/uav{i}", "slave",
                                   {**slave_params(mission, i), **link}, params_file, node_env, log_dir, prefix))
    return children


def stop_children(children: list, log_dir: Any) -> list[str]:
    """SIGINT every node process still running, wait (kill after 10 s); notes on failures."""
    for c in children:
        if c.poll() is None:
            c.send_signal(signal.SIGINT)
    for c in children:
        try:
            c.wait(timeout=10)
        except subprocess.TimeoutExpired:
            c.kill()
            c.wait()
    failed = [c for c in children if c.returncode not in (0, -signal.SIGINT, 130)]
    return [f"{len(failed)} node process(es) failed; logs in {log_dir}"] if failed else []


def spin_to_end(executor: Any, done: Any, state: dict, wall_timeout_s: float | None, notes: list[str]) -> None:
    """Spin until the monitor settles ``done`` (its reason in ``state["reason"]``) or the wall
    timeout; an end other than every slave landed goes into ``notes``."""
    executor.spin_until_future_complete(done, timeout_sec=None if wall_timeout_s is None else wall_timeout_s + 30)
    if not done.done():
        state["reason"] = "executor stopped without reaching the end"
    if state["reason"] != "all slaves landed":
        notes.append(f"ended early: {state['reason']}")


def monitor_outcome(monitor: Any) -> tuple[dict[int, str], dict[int, dict[str, int]]]:
    """The final state of every UAV and the slaves' counters, as the monitor last saw them."""
    final_states = dict(sorted(monitor.states.items()))
    counters = {i: {k: v for k, v in c.items() if k != "state"} for i, c in monitor.counters.items() if i != 0}
    return final_states, counters


def follow_window(reader) -> tuple[TakeOff | None, float | None, float | None]:
    """From a bag's ``/uav0/protocol_tx`` and ``/uav0/fm_state``: the master's first TakeOff, and
    the Follow-me window in log seconds: from the master entering ``follow_me`` (without that
    topic: its first Coordinates; a master may send Coordinates while it climbs, before Follow me)
    to its first Land or Reform after it (σ/ε are against the setup's formation: up to its first
    change); None for what the master never sent."""
    takeoff, first_coords, t1 = None, None, None
    follow = None
    if "/uav0/fm_state" in reader.topics:
        follow = next((t_ns * 1e-9 for _tp, t_ns, data in reader.raw_messages(["/uav0/fm_state"])
                       if decode_string(data) == "follow_me"), None)
    for _topic, t_ns, data in reader.raw_messages(["/uav0/protocol_tx"]):
        try:
            msg = decode(carrier_payload(data))
        except (DecodeError, ValueError):
            continue
        t = t_ns * 1e-9
        if isinstance(msg, TakeOff) and takeoff is None:
            takeoff = msg
        elif isinstance(msg, Coordinates) and first_coords is None:
            first_coords = t
        elif isinstance(msg, (Land, Reform)) and t1 is None and first_coords is not None \
                and (follow is None or t >= follow):
            t1 = t
    t0 = follow if follow is not None and first_coords is not None else first_coords
    return takeoff, t0, t1


def errors_from_bag(bag: str | os.PathLike, span_s: float | None = None):
    """(FormationErrors, (t_start, t_end)) of a recorded flight (either engine's bag layout), over
    its Follow-me window, or over only its first ``span_s`` seconds if given (s)."""

    with BagReader(bag) as r:
        takeoff, t0, t1 = follow_window(r)
        odo = r.odometry_arrays(r"/uav[0-9]+/odom")
    if takeoff is None or t0 is None:
        raise ValueError("the master never sent TakeOff and Coordinates")
    m = odo.get("/uav0/odom")
    if m is None or len(m) < 2:
        raise ValueError("no master odometry")
    t = m.stamp_ns * 1e-9
    ids = list(takeoff.slave_ids)
    slaves = np.empty((len(t), len(ids), 2))
    for k, uid in enumerate(ids):
        s = odo.get(f"/uav{uid}/odom")
        if s is None or len(s) < 2:
            raise ValueError(f"no odometry of slave {uid}")
        ts = s.stamp_ns * 1e-9
        slaves[:, k, 0] = np.interp(t, ts, s.x)
        slaves[:, k, 1] = np.interp(t, ts, s.y)
    custom = np.asarray(takeoff.custom_offsets) if takeoff.custom_offsets else None
    form = make_formation(FormationKind.parse(takeoff.formation), len(ids), takeoff.distance, custom_offsets=custom)
    t1 = float(t[-1]) if t1 is None else t1
    if span_s is not None:
        t1 = min(t1, t0 + span_s)
    errs = flight_errors(t, np.stack([m.x, m.y], axis=-1), m.heading, slaves, form.offsets, t0, t1)
    return errs, (float(t0), float(t1))
