"""The batch engine: a whole FollowMe flight in one process, with no DDS.

It drives the same followme_core state machines, control laws and channel model as the ROS
nodes, through the same :class:`~followme_sim.world.World` (vehicle model, pilot, radio,
collisions) and the same seeds, and writes the same bag layout.  It exists for sweeps and large
swarms: idle machines are skipped (each reports its next deadline), every broadcast is decoded
once for all receivers, and setpoints reach the vehicle model in one vectorised call a step.
"""
from __future__ import annotations

import contextlib
import gc
import json
import math
import pathlib
import time

import numpy as np
from tqdm import tqdm

from followme_core.messages import Coordinates, Status
from followme_core.metrics import flight_errors
from followme_core.protocol import (
    Arm,
    FormationChanged,
    GoTo,
    Hold,
    LandNow,
    LimitPilot,
    Log,
    MasterMachine,
    MissingSlaves,
    OperatorLand,
    OperatorReform,
    Received,
    ReturnToLaunch,
    Send,
    SlaveLost,
    SlaveMachine,
    StateChanged,
    TakeOffTo,
    Tick,
    VehicleReady,
    VehicleState,
    receive_coordinates,
    resend_setpoints,
)
from followme_core.protocol.admission import Admission
from followme_msgs_py.auth import Refused, Signer, SwarmKey, Verifier, ephemeral_key
from followme_msgs_py.codec import encode
from followme_msgs_py.drops import write_counters

from . import __version__
from .mission import Mission
from .recording import FlightRecorder
from .result import FlightResult
from .world import World

VEHICLE_STATE_PERIOD_S = 0.2   # how often watching slaves hear their own vehicle's state
LANDING_GRACE_S = 180.0        # after the pilot ends, how long the swarm may take to land
MAX_ADVANCE_S = 0.1            # while the master climbs, its state is read at least this often
MAX_SEGMENT_S = 5.0            # the loop comes back at least this often (progress, time limits)


def mission_record(mission: Mission, engine: str) -> dict:
    """The bag's mission record: everything needed to analyse and to repeat the run."""
    ids = list(range(1, mission.uavs))
    formation = mission.formation_layout()
    return {"mission": mission.to_dict(), "slave_ids": ids, "offsets": formation.offsets.tolist(),
            "origin": list(mission.origin), "engine": engine, "version": __version__,
            "formation": mission.formation, "distance_m": mission.distance_m, "period_s": mission.period_s,
            "controller": mission.controller, "loss": mission.loss, "seed": mission.seed}


class BatchEngine:
    """One flight.  ``run()`` returns a :class:`FlightResult` and leaves the bag closed."""

    def __init__(self, mission: Mission, bag: str | pathlib.Path | None, *, key: SwarmKey | None = None,
                 insecure: bool = False) -> None:
        """``key``: the swarm key (default: an ephemeral one for this flight); ``insecure``: frames
        carry no tag and are not verified (the paper's protocol, bit for bit)."""
        self.mission = m = mission
        self.world = World(m)
        self.land_command_s: float | None = None
        self.master = MasterMachine(m.master_config())
        law = m.control_law()
        self.slaves = [SlaveMachine(m.slave_config(i), law=law) for i in range(1, m.uavs)]
        self.machines = [self.master, *self.slaves]
        self.key = None if insecure else (key or ephemeral_key())
        self._encoders = ([encode] * m.uavs if self.key is None
                          else [Signer(self.key).encode for _ in range(m.uavs)])  # one boot id per UAV
        self.verifier = Verifier(self.key, cache=0)  # each frame is opened once for all its receivers
        self.master_admission = Admission(counters={})
        self.deadline = np.full(m.uavs, np.inf)
        self.recorder = FlightRecorder(pathlib.Path(bag), m.uavs, m.record_rate_hz, self.world.frame) if bag else None
        self.states: dict[int, list[tuple[float, str]]] = {i: [(0.0, "start")] for i in range(m.uavs)}
        self.logs: list[str] = []
        self.follow_window: list[float] = [math.nan, math.nan]
        self.first_change_s = math.inf  # the first formation change in flight (σ/ε stop there)
        self._watch: set[int] = set(range(1, m.uavs))  # slaves whose state machine reads their vehicle

    # --- action dispatch -------------------------------------------------------------------
    def _do(self, uav: int, actions: list, now: float) -> None:
        w, rec = self.world, self.recorder
        for a in actions:
            if isinstance(a, Send):
                frame = self._encoders[uav](a.msg)
                # the uplink is addressed to the master; a Status is for everyone (the separation guard)
                receivers = None if uav == 0 or isinstance(a.msg, Status) else np.array([0])
                w.transmit(uav, frame, receivers)
                if rec:
                    rec.protocol(now, uav, "tx", rec.carrier(frame))
            elif isinstance(a, GoTo):
                w.goto(uav, a.setpoint)
                if rec:
                    rec.setpoint(now, uav, a.setpoint)
            elif isinstance(a, StateChanged):
                self.states[uav].append((now, a.new))
                if uav:
                    if self.machines[uav].needs_vehicle_state:
                        self._watch.add(uav)
                    else:
                        self._watch.discard(uav)
                if rec:
                    rec.fm_state(now, uav, a.new)
                if uav == 0 and a.new == "taking_off":
                    w.start_pilot()
                elif uav == 0 and a.new == "follow_me":
                    self.follow_window[0] = now
                elif uav == 0 and a.new == "landing":
                    self.follow_window[1] = now
            elif isinstance(a, Arm):
                w.arm(uav)
            elif isinstance(a, TakeOffTo):
                w.takeoff(uav, a.altitude_m)
            elif isinstance(a, Hold):
                w.hold(uav)
            elif isinstance(a, LandNow):
                w.land(uav)
            elif isinstance(a, ReturnToLaunch):
                w.rtl(uav)
            elif isinstance(a, LimitPilot):
                w.limit_pilot(uav, a.params)
                self.logs.append(f"{now:8.2f} uav{uav}: pilot limits {a.params}")
            elif isinstance(a, (Log, MissingSlaves, SlaveLost, FormationChanged)):
                self.logs.append(f"{now:8.2f} uav{uav}: {a}")
                if isinstance(a, FormationChanged) and a.revision:
                    self.first_change_s = min(self.first_change_s, now)
                if rec and isinstance(a, (SlaveLost, FormationChanged)):
                    rec.formation(now, json.dumps(self.master.formation_report()))
        machine = self.machines[uav]
        self.deadline[uav] = machine.next_deadline()

    def _vehicle_state(self, i: int, now: float) -> VehicleState:
        mdl = self.world.model
        pos = mdl.measured_pos(i)
        return VehicleState(now=now, position=pos, velocity=mdl.vel[i].copy(), heading=float(mdl.yaw[i] % (2 * np.pi)),
                            yaw_rate=float(mdl.yaw_rate[i]), landed=bool(mdl.landed[i]), armed=bool(mdl.armed[i]))

    def _deliver(self, now: float) -> None:
        """Hand every frame due now to its receivers.  Frames arrive grouped per transmission
        (one decode each); a Coordinates broadcast goes to its slaves in one batched call."""
        for receivers, _tx, frame in self.world.deliveries_grouped():
            self._deliver_frame(now, frame, receivers.tolist())

    def _deliver_frame(self, now: float, frame: bytes, receivers: list[int]) -> None:
        rec = self.recorder
        if rec:
            rec.protocol_many(now, receivers, "rx", rec.carrier(frame))
        try:
            opened = self.verifier.open(frame)
        except Refused:
            return  # counted by the verifier
        msg, epoch = opened.msg, opened.epoch
        if 0 in receivers and not self._master_admits(msg, epoch, now):
            receivers = [rx for rx in receivers if rx]
        if not isinstance(msg, Coordinates):
            for rx in receivers:
                self._do(rx, self.machines[rx].handle(Received(now, msg, epoch)), now)
            return
        slaves = [rx for rx in receivers if rx]
        for rx in receivers:
            if not rx:
                self._do(rx, self.master.handle(Received(now, msg, epoch)), now)
        res = receive_coordinates([self.machines[rx] for rx in slaves], msg, now, epoch)
        if res.following:
            ids = [slaves[k] for k in res.following]
            idx = np.asarray(ids)
            self.world.goto_many(idx, res.setpoints)
            if rec:
                rec.setpoints(now, ids, res.setpoints)
            machines = self.machines
            self.deadline[idx] = [machines[uav].next_deadline() for uav in ids]
        for k, actions in res.others.items():
            self._do(slaves[k], actions, now)

    def _tick_due(self, now: float) -> None:
        """Tick every machine whose deadline is due; followers that only re-evaluate their law
        are served by one vectorised call per leader state."""
        due = np.flatnonzero(self.deadline <= now + 1e-9).tolist()
        slaves = [k for k in due if k]
        if len(slaves) > 1:
            groups, rest = resend_setpoints([self.machines[k] for k in slaves], now)
            rec = self.recorder
            for ks, batch in groups:
                ids = [slaves[j] for j in ks]
                idx = np.asarray(ids)
                self.world.goto_many(idx, batch)
                if rec:
                    rec.setpoints(now, ids, batch)
                self.deadline[idx] = [self.machines[uav].next_deadline() for uav in ids]
            due = ([0] if due and due[0] == 0 else []) + [slaves[j] for j in rest]
        for k in due:
            self._do(k, self.machines[k].handle(Tick(now)), now)

    def _scripted(self, what: tuple, now: float) -> None:
        """A scripted moment: a late slave's node starts, or the operator changes the formation."""
        if what[0] == "ready":
            uav = what[1]
            self._do(uav, self.machines[uav].handle(self._vehicle_state(uav, now)), now)
            self._do(uav, self.machines[uav].handle(VehicleReady(now)), now)
        else:
            self._do(0, self.master.handle(OperatorReform(now, formation=what[1], distance_m=what[2])), now)

    def _master_admits(self, msg, epoch: int | None, now: float) -> bool:
        """The master's freshness check of an authenticated uplink frame (the slaves' is in their machine)."""
        return epoch is None or self.master_admission.check(msg.sender, msg.seq, msg.stamp, epoch, now) is None

    def counters(self) -> dict[int, dict[str, int]]:
        """Each UAV's counters: the slaves' machines, and for the master (0) its machine's, its
        freshness refusals and the tag refusals of the shared medium (every frame is opened once)."""
        out = {0: dict(self.master.counters, **self.verifier.counters, **self.master_admission.counters)}
        out.update((i, dict(s.counters)) for i, s in enumerate(self.slaves, start=1))
        return out

    # --- main loop -------------------------------------------------------------------------
    def run(self, progress: bool = False) -> FlightResult:
        with _no_cyclic_gc():
            return self._run(progress)

    def _run(self, progress: bool) -> FlightResult:
        m, w = self.mission, self.world
        wall0 = time.perf_counter()
        if self.recorder:
            self.recorder.mission(mission_record(m, "batch"))
            self.recorder.origin(*m.origin)
        late = dict(m.late_slaves)  # slaves whose node starts later: VehicleReady then
        for i, machine in enumerate(self.machines):
            self._do(i, machine.handle(self._vehicle_state(i, 0.0)), 0.0)
            if i not in late:
                self._do(i, machine.handle(VehicleReady(0.0)), 0.0)
        # scripted moments: (sim s, what) in time order
        script = sorted([(t, ("ready", i)) for i, t in late.items()]
                        + [(t, ("reform", f, d)) for t, f, d in m.reforms], key=lambda e: e[0])
        trace_len = w.pilot.duration_s
        pilot_len = m.duration_s if m.duration_s is not None else trace_len  # progress bar's total
        hard_stop = pilot_len + 600.0
        next_watch = 0.0
        next_telemetry = 0.0
        telemetry_period = 1.0 / m.telemetry_hz if m.telemetry_hz else 0.0
        bar = _progress(progress, pilot_len)
        land_sent = False
        rec = self.recorder
        try:
            while True:
                # Step straight to the next moment a state machine can act: a deadline, a
                # delivery, a state check.  Stick changes, record samples and collision checks
                # happen inside the world's advance, in compiled code.
                now = w.time
                t_next = min(float(self.deadline.min()), w.radio.next_delivery_time(), now + MAX_SEGMENT_S)
                if self.master.needs_vehicle_state or m.stop_on_collision:
                    t_next = min(t_next, now + MAX_ADVANCE_S)  # (stop within 0.1 s of a first collision)
                if telemetry_period:
                    t_next = min(t_next, next_telemetry)
                if self._watch:
                    t_next = min(t_next, next_watch)
                if w.pilot.start_time is not None and not land_sent:
                    t_next = min(t_next, m.pilot_end_s(w.pilot.start_time, trace_len))
                if script:
                    t_next = min(t_next, script[0][0])
                w.advance_to(t_next, rec)
                now = w.time
                while script and script[0][0] <= now + 1e-9:
                    self._scripted(script.pop(0)[1], now)
                if m.stop_on_collision and w.collisions.events:
                    self.logs.append(f"{now:8.2f} stopped at the first collision")
                    break
                self._deliver(now)
                if now + 1e-9 >= next_telemetry:
                    next_telemetry = now + telemetry_period
                    self._do(0, self.master.handle(self._vehicle_state(0, now)), now)
                if self._watch and now + 1e-9 >= next_watch:
                    next_watch = now + VEHICLE_STATE_PERIOD_S
                    for k in sorted(self._watch):
                        self._do(k, self.machines[k].handle(self._vehicle_state(k, now)), now)
                self._tick_due(now)
                started = w.pilot.start_time
                if bar is not None and not land_sent:
                    shown = now if m.duration_s is not None else (now - started if started is not None else 0.0)
                    bar.update(max(0.0, min(shown, pilot_len) - bar.n))  # tqdm throttles redraws
                if started is not None and not land_sent:
                    end = m.pilot_end_s(started, trace_len)
                    if now + 1e-9 >= end:
                        land_sent = True
                        self.land_command_s = now
                        self._do(0, self.master.handle(OperatorLand(now)), now)
                        if not bool(w.model.landed[0]):
                            w.land(0)  # the pilot lands the master at the end of the flight
                if land_sent and self.master.state.value == "finished" and all(
                        s.state.value in ("landed", "fault") or s.master_id is None for s in self.slaves):
                    break  # slaves that never joined (out of range at discovery) stay on the ground
                if now > hard_stop or (land_sent and now - m.pilot_end_s(started, trace_len) > LANDING_GRACE_S):
                    self.logs.append(f"{now:8.2f} timed out before every slave landed")
                    break
        finally:
            if bar is not None:
                bar.close()
        return self._result(time.perf_counter() - wall0)

    def _result(self, wall: float) -> FlightResult:
        m, w = self.mission, self.world
        errors = None
        window = None
        notes = []
        if self.recorder:
            tracks = self.recorder.tracks()
        else:
            tracks = None
        t0, t1 = self.follow_window
        if tracks is not None and math.isfinite(t0):
            t1 = t1 if math.isfinite(t1) else float(tracks.t[-1])
            t1 = min(t1, self.first_change_s)  # σ/ε are against the setup's formation
            offsets = np.asarray(mission_record(m, "batch")["offsets"])
            try:
                errors = flight_errors(tracks.t, tracks.pos[:, 0], tracks.heading[:, 0], tracks.pos[:, 1:],
                                       offsets, t0, t1)
                window = (round(t0, 3), round(t1, 3))
            except ValueError as exc:
                notes.append(str(exc))
        left = [i for i, s in enumerate(self.slaves, start=1) if s.master_id is None]
        if left:
            notes.append(f"{len(left)} slaves never joined the swarm (not heard during discovery): {left[:10]}")
        result = FlightResult(mission=m, bag=self.recorder.path if self.recorder else None, engine="batch",
                              sim_time_s=w.time, wall_time_s=wall,
                              final_states={i: mch.state.value for i, mch in enumerate(self.machines)},
                              counters={i: c for i, c in self.counters().items() if i},
                              collisions=list(w.collisions.events), errors=errors, follow_window_s=window,
                              notes=notes + [line for line in self.logs if "timed out" in line or "stopped" in line],
                              land_command_s=self.land_command_s)
        if self.recorder:
            write_counters(self.recorder.writer, int(round(w.time * 1e9)), self.counters())
            self.recorder.close({"summary": json.dumps(result.summary())})
        return result


@contextlib.contextmanager
def _no_cyclic_gc():
    """A flight allocates millions of short-lived, acyclic objects (events, actions, setpoints)
    that reference counting frees at once; the cyclic collector only rescans them (8 % of a
    1000-UAV flight).  It is off for the flight and back on, as it was, afterwards."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def _progress(enabled: bool, total: float):
    if not enabled:
        return None

    return tqdm(total=round(total, 1), unit="s", desc="flight (sim time)",
                bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} s [{elapsed}<{remaining}]")


def run_batch(mission: Mission, bag: str | pathlib.Path | None, progress: bool = False, *,
              key: SwarmKey | None = None, insecure: bool = False) -> FlightResult:
    """Fly ``mission`` with the batch engine, writing ``bag`` (None: no bag, no σ/ε).  ``key``:
    the swarm key (default: an ephemeral one); ``insecure``: no authentication."""
    return BatchEngine(mission, bag, key=key, insecure=insecure).run(progress=progress)
