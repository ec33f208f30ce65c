"""Bring-up of a whole FollowMe flight through the ROS graph: :func:`run_ros`, the simulated-vehicle
back-end (the MAVLink back-end is :mod:`.launch_mavlink`; what both share is :mod:`.launch_common`).

Default: the sim node, the master, N−1 slaves, the recorder and a small monitor, all in this
process on one ``rclpy.experimental.EventsExecutor`` in a fresh rclpy Context.  ``processes=True``:
the master and every slave run as their own OS process (``python -m followme_nodes.master_node`` /
``slave_node`` with ``--ros-args``), talking to the sim and recorder of this process over real DDS
(loopback discovery only).  Every process has use_sim_time; the sim node owns ``/clock``.

The run ends when every slave reports ``landed`` on its ``fm_state`` (or the sim time limit /
``wall_timeout_s`` passes).  σ and ε come from the bag: the slot order and offsets from the master's
TakeOff, the Follow-me window from its first Coordinates to its first Land (log times on the sim
clock), the tracks from ``/uav{id}/odom`` (header stamps), through followme_core.metrics.flight_errors.
"""
from __future__ import annotations

import inspect
import os
import pathlib
import subprocess
import tempfile
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rclpy.task import Future
from tqdm import tqdm

from followme_core.protocol.admission import DEFAULT_MAX_AGE_S
from followme_msgs_py import topics as T
from followme_msgs_py.drops import write_counters
from followme_msgs_py.env import ensure_localhost_discovery
from followme_msgs_py.ros_runtime import (
    SharedSimTime,
    load_params_file,
    make_executor,
    overrides,
    params_for,
    tear_down,
)
from followme_sim.batch import mission_record
from followme_sim.mission import Mission
from followme_sim.result import FlightResult
from followme_sim.sim_node import SimNode

from .launch_common import (
    Monitor,
    bag_topics,
    errors_from_bag,
    link_params,
    master_params,
    monitor_outcome,
    slave_params,
    spawn_protocol_nodes,
    spin_to_end,
    stop_children,
)
from .launch_mavlink import run_mavlink
from .master_node import MasterNode
from .recorder_node import RecorderNode
from .slave_group import SlaveGroupNode
from .slave_node import SlaveNode

# Above BLOCK_ABOVE vehicles an in-process flight puts the vehicle interfaces and followers of each
# BLOCK_SIZE followers in their own rclpy Context on their own DDS domain (see run_ros): Fast DDS
# pairs every new endpoint with every endpoint of the other kind in its participant, so one
# participant holding the whole swarm costs (writers x readers) at bring-up and teardown.
BLOCK_SIZE = 50  # the block-size comparison at N = 1000 is in bench/results/ros.json (bench_ros --block-sizes)
BLOCK_ABOVE = 200
MAX_DOMAIN_ID = 232  # the highest domain id of Fast DDS's default port mapping
LAND_TIMEOUT_S = 240.0   # sim seconds allowed after the pilot's trace ends for every slave to land
SETUP_ALLOWANCE_S = 300.0  # sim seconds allowed for hello / take-off / slot before the pilot starts


def _shared_slave_timers(node, slaves: list) -> None:
    """One sim-time timer per distinct period on ``node`` drives every in-process slave's Tick and
    counters (instead of two timers per slave; same instants: every timer starts at sim time 0)."""
    ticks: dict[float, list] = {}
    counters: dict[float, list] = {}
    for s in slaves:
        ticks.setdefault(s.tick_period, []).append(s.tick)
        counters.setdefault(s.counters_period, []).append(s.publish_counters)
    clock = node.get_clock()  # attached to the same shared sim time as every slave's clock
    for period, calls in ticks.items():
        def tick(calls=calls) -> None:
            now = clock.now().nanoseconds * 1e-9
            for c in calls:
                c(now)
        node.create_timer(period, tick)
    for period, calls in counters.items():
        def publish(calls=calls) -> None:
            for c in calls:
                c()
        node.create_timer(period, publish)


def _at_sim_times(node, events: list[tuple[float, Any]], act) -> None:
    """Call ``act(what)`` for each (sim s, what) of ``events`` once the sim clock passes its time
    (a timer on ``node``'s sim clock, every 0.1 s)."""
    pending = sorted(events, key=lambda e: e[0])

    def due() -> None:
        now = node.get_clock().now().nanoseconds * 1e-9
        while pending and pending[0][0] <= now:
            act(pending.pop(0)[1])

    node.create_timer(0.1, due)


def _set_formation(master: MasterNode, kind: str, distance_m: float) -> None:
    """The operator's scripted formation change: the master's ``formation`` and ``distance_m``
    parameters set together, as ``followme formation set`` does over its service."""
    master.set_parameters_atomically([Parameter("formation", value=str(kind)),
                                      Parameter("distance_m", value=float(distance_m))])


def run_ros(mission: Mission, bag: str | os.PathLike, *, processes: bool = False, rtf: float = 0.0,
            progress: bool = True, params_file: str | None = None, vehicles: str = "sim",
            connect: Sequence[str] = (), wall_timeout_s: float | None = None, clock_period: float = 0.1,
            probe: Any = None, slave_group: bool | None = None, block_size: int | None = None,
            block_domain: int | None = None, key_file: str | os.PathLike | None = None,
            insecure: bool = False, origin: Sequence[float] | None = None,
            node_host: Any = None) -> FlightResult:
    """Fly ``mission`` through the ROS graph, record ``bag``, return the FlightResult.

    ``probe``: optional callable(context) → node added to the executor (benchmarks, tests).
    ``slave_group`` (in-process only): every follower in one
    :class:`~followme_nodes.slave_group.SlaveGroupNode` (same per-vehicle topics and endpoints)
    instead of a node each; None: only for swarms over 50 whose followers share their parameters.

    ``block_size`` (in-process only; None: ``BLOCK_SIZE`` above ``BLOCK_ABOVE`` vehicles, else 0 =
    off): followers 1..N−1 in blocks of this many, each block's vehicle interfaces (the sim's
    endpoints for them) and its SlaveGroupNode in their own rclpy Context on DDS domain
    ``block_domain + k`` (default: this process's domain + 1 + k).  Topics and endpoints stay
    per vehicle, one executor spins every context, the sim, master, recorder, monitor, /clock and
    /followme/origin stay on the process's domain; but a tool outside the process sees block k's
    vehicles only on domain ``block_domain + k``.  Bring-up and teardown then grow linearly with
    the swarm instead of with the product of its writers and readers.

    ``probe(context)`` or ``probe(context, context_of)``: ``context_of(uav_id)`` is the Context of
    that vehicle's interface; it may return one node or a list of nodes.

    ``key_file``: the swarm key (default: an ephemeral key of this flight); ``insecure``: the
    protocol frames are neither signed nor verified.  ``node_host`` (with ``processes``): see
    :func:`spawn_protocol_nodes`.
    """
    if vehicles == "mavlink":
        return run_mavlink(mission, bag, connect=connect, processes=processes, rtf=rtf, progress=progress,
                           params_file=params_file, wall_timeout_s=wall_timeout_s, clock_period=clock_period,
                           probe=probe, origin=origin)
    if origin is not None:   # the simulated swarm flies where it is told
        mission = mission.with_(origin=tuple(float(x) for x in origin))
    if vehicles != "sim":
        from .cli import UserError  # lazy: the command line imports this module, not the other way round

        raise UserError(f"--vehicles {vehicles} is not supported by the ROS engine (sim or mavlink)")
    if mission.late_slaves and processes:
        from .cli import UserError  # lazy: the command line imports this module, not the other way round

        raise UserError("late-starting slaves need the in-process ROS engine or the batch engine")
    if mission.reforms and processes:
        from .cli import UserError

        raise UserError("scripted formation changes need the in-process ROS engine (use followme formation set "
                        "on a running swarm)")
    ensure_localhost_discovery()
    bag = pathlib.Path(bag)
    params = load_params_file(params_file)
    n = mission.uavs
    big = n > 50  # parameter services and rosout cost thousands of endpoints at scale
    node_kw: dict[str, Any] = {"start_parameter_services": not big, "enable_rosout": not big}
    # and each node's ~/get_type_description service: two more endpoints per node in the graph
    # messages every endpoint creation republishes (bring-up cost grows with the square of the total)
    lean = {"start_type_description_service": False} if big else {}
    if block_size is None:
        block_size = BLOCK_SIZE if n > BLOCK_ABOVE and not processes else 0
    block_size = 0 if processes else max(int(block_size), 0)
    wall0 = time.monotonic()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    contexts = [ctx]
    nodes: list = []
    children: list[subprocess.Popen] = []
    executor = None
    log_dir = pathlib.Path(tempfile.mkdtemp(prefix="followme-ros-"))
    link = link_params(log_dir, key_file, insecure)
    if processes and not insecure:
        # stamps are sim time: at rtf k a frame d wall seconds late is k·d sim seconds old, so the
        # age limit scales with rtf (node processes run free of the sim's steps; as fast as
        # possible, k is unbounded: a minute of sim time)

        link["max_age_s"] = DEFAULT_MAX_AGE_S * max(1.0, rtf) if rtf > 0 else 60.0
    recorder = None
    bar = None
    notes: list[str] = []
    sim = None
    # In-process nodes share one /clock subscription (SharedSimTime); child processes have their own.
    shared = None if processes else SharedSimTime()
    own_clock = {"use_sim_time": shared is None}
    try:
        blocks: list = []  # (context, the sim's interface node, follower ids) per block
        if block_size and n > 1:
            base = ctx.get_domain_id() + 1 if block_domain is None else int(block_domain)
            ids = list(range(1, n))
            chunks = [ids[k:k + block_size] for k in range(0, len(ids), block_size)]
            if base < 0 or base + len(chunks) - 1 > MAX_DOMAIN_ID:
                raise ValueError(f"{len(chunks)} vehicle blocks from domain {base} pass domain {MAX_DOMAIN_ID}: "
                                 f"use a lower ROS_DOMAIN_ID or larger blocks")
            for k, chunk in enumerate(chunks):
                c = rclpy.Context()
                rclpy.init(context=c, domain_id=base + k)
                contexts.append(c)
                nd = rclpy.create_node(f"sim_block{k}", context=c, parameter_overrides=overrides(lean), **node_kw)
                nodes.append(nd)
                blocks.append((c, nd, chunk))

        def block_of(i: int):
            return blocks[(i - 1) // block_size] if blocks and i > 0 else None

        def context_of(i: int):
            b = block_of(i)
            return ctx if b is None else b[0]

        # /clock subscribers to wait for: each child's own, the shared one, the recorder's bag topic
        wait_subs = (n + 2) if processes else 2
        sim_over = {**params_for(params, "sim", "/"), "rtf": float(rtf), "wait_subscribers": wait_subs,
                    "clock_period_s": float(clock_period), **lean}
        sim = SimNode(mission=mission, context=ctx, parameter_overrides=overrides(sim_over),
                      interface_node=lambda i: (block_of(i) or (None, None))[1], **node_kw)
        nodes.append(sim)
        rec_over = {**params_for(params, "recorder", "/"), "bag": str(bag), "topics": bag_topics(n), "regex": [""],
                    "use_sim_time": True, **own_clock, **lean}
        # odom and fix go from the sim straight into the bag (same bytes, log time = the sim time
        # they are published at, as a subscribed recorder sees them); processes too: the sim is here

        # odom, fix, protocol_rx (published by the sim), protocol_tx and setpoint (received by it) and,
        # in-process, every fm_state go straight into the bag: no recorder subscription per vehicle
        # (each DDS endpoint costs bring-up time in proportion to the endpoints already there)
        per_uav = (T.ODOM, T.FIX, T.PROTOCOL_RX, T.PROTOCOL_TX, T.SETPOINT) + (() if processes else (T.FM_STATE,))
        tapped = ([T.uav_topic(i, x) for i in range(n) for x in per_uav] + [T.TF, T.TF_STATIC]
                  + ([] if processes else [T.uav_topic(0, T.FORMATION)]))
        recorder = RecorderNode(context=ctx, parameter_overrides=overrides(rec_over), tapped=tapped, **node_kw)
        sim.tap = recorder.write_tapped

        recorder.writer.write_mission(mission_record(mission, "ros"))
        nodes.append(recorder)
        if shared is not None:
            shared.attach(recorder)

        def node_tap(topic: str, data: bytes) -> None:  # in-process nodes' fm_state, at the sim time
            recorder.write_tapped(topic, int(round(sim.world.time * 1e9)), data)
        mon_node = rclpy.create_node("followme_launch", context=ctx, parameter_overrides=overrides(lean), **node_kw)
        nodes.append(mon_node)
        if probe is not None:
            try:  # probe(context) as before, or probe(context, context_of)
                two = len(inspect.signature(probe).parameters) >= 2
            except (TypeError, ValueError):
                two = True
            made = probe(ctx, context_of) if two else probe(ctx)
            nodes.extend(made if isinstance(made, (list, tuple)) else [made])
        monitor = Monitor(mon_node, n)
        if processes:
            monitor.attach()
            children.extend(spawn_protocol_nodes(mission, params_file, log_dir, link, node_host))
        else:
            mp = {**params_for(params, "master", "/uav0"), **master_params(mission), **link, **own_clock, **lean}
            master = MasterNode(context=ctx, parameter_overrides=overrides(mp), tap=node_tap, **node_kw)
            nodes.append(master)
            shared.attach(master)
            sps = {i: {**params_for(params, "slave", f"/uav{i}"), **slave_params(mission, i), **link, **own_clock,
                       **lean}
                   for i in range(1, n)}
            common = [{k: v for k, v in p.items() if k != "uav_id"} for p in sps.values()]
            same = all(c == common[0] for c in common)
            if blocks and not same:
                raise ValueError("vehicle blocks need every follower to have the same parameters (block_size=0)")
            if slave_group is None:
                slave_group = big and same and not mission.late_slaves
            if mission.late_slaves and (slave_group or blocks):
                raise ValueError("late-starting slaves run as slave nodes of their own (no slave group, no blocks)")
            watched: dict[int, Any] = {0: master}
            if (slave_group or blocks) and n > 1:
                groups = [(c, chunk) for c, _nd, chunk in blocks] or [(ctx, list(range(1, n)))]
                for k, (c, chunk) in enumerate(groups):
                    gp = {**params_for(params, "slaves", "/"), **common[0], "uav_ids": chunk,
                          "counters_topic": not big, "log_transitions": not big}
                    group = SlaveGroupNode(context=c, node_name="slaves" if len(groups) == 1 else f"slaves{k}",
                                           parameter_overrides=overrides(gp), tap=node_tap, **node_kw)
                    nodes.append(group)
                    shared.attach(group)
                    watched.update({u.uav_id: u for u in group.units})
            else:
                late = dict(mission.late_slaves)  # their nodes start later (see _at_sim_times)
                for i in range(1, n):
                    if i in late:
                        continue
                    nodes.append(SlaveNode(uav_id=i, context=ctx, parameter_overrides=overrides(sps[i]),
                                           own_timers=False, tap=node_tap, **node_kw))
                    shared.attach(nodes[-1])
                    watched[i] = nodes[-1]
                _shared_slave_timers(mon_node, [nd for nd in nodes if isinstance(nd, SlaveNode)])
            shared.attach(mon_node)
            shared.subscribe(mon_node)
            monitor.watch(watched)
        executor = make_executor(ctx)
        for nd in nodes:
            executor.add_node(nd)

        pilot_len = sim.pilot_length_s
        if progress:
            total = pilot_len if mission.duration_s is not None else pilot_len + 60.0  # (+ set-up)
            bar = tqdm(total=round(total), unit="sim s", desc=f"ROS flight ({n} UAVs)", leave=False)

        done = Future()
        state = {"reason": ""}

        drained = Future()
        drain_s = 1.0 if processes else 0.2

        def check() -> None:
            if done.done():  # let the last fm_state / counters arrive, then stop
                if state.get("drain_until") is None:
                    state["drain_until"] = time.monotonic() + drain_s
                elif time.monotonic() >= state["drain_until"] and not drained.done():
                    drained.set_result(True)
                return
            monitor.poll(counters=False)  # the counters once at the end
            t = sim.world.time
            if bar is not None:
                bar.n = min(round(t), bar.total)
                bar.refresh()
            limit = (sim.pilot_ended_at + LAND_TIMEOUT_S if sim.pilot_ended_at is not None
                     else (sim.pilot_started_at or 0.0) + pilot_len + SETUP_ALLOWANCE_S + LAND_TIMEOUT_S)
            reason = ""
            if monitor.all_landed():
                reason = "all slaves landed"
            elif sim.finished:
                reason = "simulation stopped (collision or max_time)"
            elif t > limit:
                reason = f"sim time limit {limit:.0f} s"
            elif wall_timeout_s is not None and time.monotonic() - wall0 > wall_timeout_s:
                reason = f"wall timeout {wall_timeout_s:.0f} s"
            elif processes and any(c.poll() is not None for c in children):
                reason = "a node process exited"
            if reason and not done.done():
                sim.finished = True
                state["reason"] = reason
                done.set_result(reason)

        mon_node.create_timer(0.1, check, clock=Clock(clock_type=ClockType.STEADY_TIME))
        if mission.reforms and not processes:
            _at_sim_times(mon_node, [(t, (kind, d)) for t, kind, d in mission.reforms],
                          lambda what: _set_formation(master, *what))
        if mission.late_slaves and not processes:
            def start_slave(i: int) -> None:  # a follower whose node starts late: it joins the flying swarm
                nd = SlaveNode(uav_id=i, context=ctx, parameter_overrides=overrides(sps[i]), tap=node_tap, **node_kw)
                shared.attach(nd)
                nodes.append(nd)
                watched[i] = nd
                executor.add_node(nd)

            _at_sim_times(mon_node, [(t, i) for i, t in mission.late_slaves], start_slave)
        spin_to_end(executor, done, state, wall_timeout_s, notes)
        # let the last fm_state / counters arrive: one more spin, ended by check() (a spin_once loop
        # here re-collected every node's entities on each call: minutes with 1000 nodes)
        if done.done():
            executor.spin_until_future_complete(drained, timeout_sec=drain_s + 10.0)
        monitor.poll()
        sim_time = sim.world.time
        land_command = sim.pilot_ended_at
        collisions = list(sim.collisions)
        final_states, counters = monitor_outcome(monitor)

        write_counters(recorder.writer, int(round(sim_time * 1e9)), monitor.counters)  # the master's too
    finally:
        if bar is not None:
            bar.close()
        notes.extend(stop_children(children, log_dir))
        if recorder is not None:
            recorder.close()
        tear_down(executor, nodes, contexts)
    wall = time.monotonic() - wall0
    errors, window = None, None
    try:
        errors, window = errors_from_bag(bag)
    except ValueError as exc:
        notes.append(f"no σ/ε: {exc}")
    return FlightResult(mission=mission, bag=bag, engine="ros" + ("-processes" if processes else ""),
                        sim_time_s=sim_time, wall_time_s=wall, final_states=final_states, counters=counters,
                        collisions=collisions, errors=errors, follow_window_s=window, notes=notes,
                        land_command_s=land_command)


