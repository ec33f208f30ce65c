"""One FollowMe flight on real ArduCopter SITL, run inside a loopback-only network namespace.

Run it as ``unshare -n python netns_flight.py SPEC.json OUT.json`` (see :func:`run_in_netns`):
it brings loopback up, starts one SITL instance per vehicle (its own working folder, its own
system id, ``--home`` where the spec says), flies ``followme fly --vehicles mavlink`` in this
process (``run_ros``), carries out the spec's scenario events during the flight, kills every
SITL instance by its process id, and writes what happened to OUT.json.  SITL listens on every
interface: outside such a namespace this script refuses to start it.

SPEC keys: ``binary``, ``parm``, ``homes`` ([[lat, lon, alt, heading_deg], ...], master first),
``speedup``, ``workdir``, ``mission`` (Mission fields), ``bag``, ``wall_timeout_s``,
``origin`` (optional), ``events`` (optional list, see :class:`Scenario`), ``clock_period_s``
(optional, the /clock tick, default :data:`CLOCK_PERIOD_S`), ``nice`` (optional, added to this
process's niceness, and so SITL's: a negative value needs the privilege to raise priority).
"""
from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys
import time
from typing import Any

SITL_PORT_BASE, SITL_PORT_STEP = 5760, 10
EXTRA_GCS_PORT = 2   # SITL instance I also serves MAVLink on TCP 5760 + 10 I + 2 (its SERIAL1)
# /clock tick, s of sim time.  Real autopilots sample on their own clocks: every ROS time (the
# odometry stamps' anchor, the followers' extrapolation to "now") is this coarse, so one model
# step (0.02 s) rather than the simulated flights' 0.1 s.
CLOCK_PERIOD_S = 0.02


def only_loopback() -> bool:
    """Is this process in a network namespace whose only interface is loopback?"""
    lines = pathlib.Path("/proc/self/net/dev").read_text().splitlines()[2:]   # this process's namespace
    return [ln.split(":")[0].strip() for ln in lines] == ["lo"]


def start_sitl(spec: dict, workdir: pathlib.Path) -> list[subprocess.Popen]:
    """One SITL process per home, instance I on TCP 5760 + 10 I, system id I + 1."""
    procs = []
    parm = pathlib.Path(spec["parm"]).read_text()
    for i, home in enumerate(spec["homes"]):
        d = workdir / f"sitl{i}"
        d.mkdir(parents=True, exist_ok=True)
        defaults = d / "defaults.parm"
        extra = "".join(f"{k} {v}\n" for k, v in spec.get("sitl_params", {}).items())
        # the system id's name: MAV_SYSID since 4.7, SYSID_THISMAV before (3.5 refuses names it lacks)
        defaults.write_text(parm + f"\n{spec.get('sysid_param', 'MAV_SYSID')} {i + 1}\n" + extra)
        cmd = [spec["binary"], "--model", "+", "--speedup", str(spec.get("speedup", 1)), f"-I{i}",
               "--defaults", str(defaults), "--home", ",".join(str(float(x)) for x in home)]
        log = open(d / "sitl.log", "wb")
        procs.append(subprocess.Popen(cmd, cwd=d, stdout=log, stderr=subprocess.STDOUT, start_new_session=True))
    for i in range(len(procs)):
        port = SITL_PORT_BASE + SITL_PORT_STEP * i
        end = time.monotonic() + 30
        while not listening(port):   # never connect to find out: SITL's serial0 takes one client
            if procs[i].poll() is not None or time.monotonic() > end:
                log = (workdir / f"sitl{i}" / "sitl.log").read_text()
                raise RuntimeError(f"SITL instance {i} is not listening on {port}: {log[-1500:]}")
            time.sleep(0.2)
    return procs


def listening(port: int) -> bool:
    """Is a TCP socket of this namespace listening on ``port`` (from /proc/self/net/tcp)?"""
    for line in pathlib.Path("/proc/self/net/tcp").read_text().splitlines()[1:]:
        f = line.split()
        if f[3] == "0A" and int(f[1].rsplit(":", 1)[1], 16) == port:
            return True
    return False


def kill(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)   # its own session: the instance and nothing else
        proc.wait()


class Scenario:
    """Scenario events, checked every 0.2 s during the flight.

    * ``{"when": "all_following", "do": "kill_sitl", "uav": 2}``: kill that vehicle's SITL;
    * ``{"when": "all_following", "do": "takeover", "uav": 1, "hold_s": 10}``: a second ground
      station (the pilot) switches that vehicle to LOITER, and back to GUIDED after ``hold_s``;
    * ``{"when": "all_following", "do": "exit", "after_s": 5}``: the whole flight process dies
      (bridges and protocol nodes) after that many wall seconds; SITL is left flying, watched
      for ``watch_s`` by a plain MAVLink connection, then killed.
    ``when`` may also be ``{"state": "following", "uav": k}``.
    """

    def __init__(self, events: list[dict], procs: list[subprocess.Popen], log: list) -> None:
        self.events = [dict(e, done=False) for e in events]
        self.procs = procs
        self.log = log
        self.t0 = time.monotonic()
        self.pending_back: list[tuple[float, Any, int]] = []

    def _note(self, text: str) -> None:
        self.log.append({"t_wall": round(time.monotonic() - self.t0, 2), "event": text})

    def due(self, ev: dict, states: dict[int, str], n: int) -> bool:
        w = ev["when"]
        if w == "all_following":
            return all(states.get(i) == "following" for i in range(1, n))
        return states.get(int(w["uav"])) == w["state"]

    def poll(self, states: dict[int, str], n: int) -> None:
        now = time.monotonic()
        for t, conn, sysid in list(self.pending_back):
            if now >= t:
                conn.mav.set_mode_send(sysid, 1, 4)   # SET_MODE GUIDED
                self._note(f"pilot handed uav{sysid - 1} back (GUIDED)")
                self.pending_back.remove((t, conn, sysid))
        for ev in self.events:
            if ev["done"] or not self.due(ev, states, n):
                continue
            ev.setdefault("due_at", now)
            if now - ev["due_at"] < float(ev.get("delay_s", 0.0)):
                continue
            ev["done"] = True
            if ev["do"] == "kill_sitl":
                kill(self.procs[int(ev["uav"])])
                self._note(f"killed SITL of uav{ev['uav']} (pid {self.procs[int(ev['uav'])].pid})")
            elif ev["do"] == "takeover":
                from pymavlink import mavutil

                k = int(ev["uav"])
                port = SITL_PORT_BASE + SITL_PORT_STEP * k + EXTRA_GCS_PORT
                conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=254, source_component=190)
                conn.mav.set_mode_send(k + 1, 1, 5)    # SET_MODE LOITER (every ArduCopter knows it)
                self._note(f"pilot took uav{k} over (LOITER)")
                self.pending_back.append((now + float(ev.get("hold_s", 10.0)), conn, k + 1))
            elif ev["do"] == "exit":
                self._note("flight process exits")
                self.exit_at = now + float(ev.get("after_s", 0.0))


def watch_after_exit(n: int, watch_s: float) -> list[dict]:
    """After the flight process died: each autopilot's mode and altitude over ``watch_s`` wall s."""
    from pymavlink import mavutil

    out = []
    conns = [mavutil.mavlink_connection(f"tcp:127.0.0.1:{SITL_PORT_BASE + SITL_PORT_STEP * k + EXTRA_GCS_PORT}",
                                        source_system=250, source_component=190) for k in range(n)]
    for k, c in enumerate(conns):   # SITL's serial1 streams nothing until asked
        c.mav.request_data_stream_send(k + 1, 1, mavutil.mavlink.MAV_DATA_STREAM_POSITION, 2, 1)
    end = time.monotonic() + watch_s
    last: dict[int, dict] = {}
    while time.monotonic() < end:
        for k, c in enumerate(conns):
            m = c.recv_match(type=["HEARTBEAT", "GLOBAL_POSITION_INT"], blocking=False)
            while m is not None:
                d = last.setdefault(k, {})
                if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                    d["mode"] = int(m.custom_mode)
                    d["armed"] = bool(m.base_mode & 128)
                elif m.get_type() == "GLOBAL_POSITION_INT":
                    d["rel_alt_m"] = m.relative_alt / 1000.0
                m = c.recv_match(type=["HEARTBEAT", "GLOBAL_POSITION_INT"], blocking=False)
        time.sleep(0.2)
        out.append({"t": round(watch_s - (end - time.monotonic()), 1), **{str(k): dict(v) for k, v in last.items()}})
    return out


def main(spec_path: str, out_path: str) -> int:
    spec = json.loads(pathlib.Path(spec_path).read_text())
    if not only_loopback():
        print("refusing to start SITL: this network namespace has interfaces besides loopback", file=sys.stderr)
        return 2
    subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    workdir = pathlib.Path(spec["workdir"])
    events_log: list = []
    out: dict[str, Any] = {"events": events_log}
    if spec.get("nice"):   # SITL and the flight run in real time: other jobs must not starve them
        try:
            os.nice(int(spec["nice"]))
        except PermissionError:
            out["nice_refused"] = True
    out["niceness"] = os.nice(0)   # inherited by every SITL instance
    procs: list = []
    t_start = time.monotonic()
    try:
        procs = start_sitl(spec, workdir)
        out["sitl_pids"] = [p.pid for p in procs]
        pathlib.Path(out_path).with_suffix(".pids").write_text(" ".join(str(p.pid) for p in procs))
        from followme_nodes.launch import run_ros
        from followme_sim.mission import Mission

        mission = Mission.from_dict(spec["mission"])
        n = mission.uavs
        scenario = Scenario(spec.get("events", []), procs, events_log)
        first_following: dict[int, float] = {}

        def probe(ctx):
            import rclpy
            from rclpy.clock import Clock, ClockType
            from std_msgs.msg import String

            from followme_msgs_py import qos, topics

            node = rclpy.create_node("sitl_scenario", context=ctx)
            states: dict[int, str] = {}

            def on_state(i: int, s: str) -> None:
                states[i] = s
                if s == "following" and i not in first_following:
                    first_following[i] = time.monotonic() - t_start

            for i in range(n):
                node.create_subscription(String, topics.uav_topic(i, topics.FM_STATE),
                                         lambda m, i=i: on_state(i, m.data), qos.FM_STATE_QOS)

            def tick() -> None:
                scenario.poll(states, n)
                if getattr(scenario, "exit_at", None) is not None and time.monotonic() >= scenario.exit_at:
                    out["exited_at_wall_s"] = round(time.monotonic() - t_start, 2)
                    out["first_following_wall_s"] = first_following
                    pathlib.Path(out_path).write_text(json.dumps(out, default=str))
                    out["watch"] = watch_after_exit(n, float(spec.get("watch_s", 30.0)))
                    for p in procs:
                        kill(p)
                    pathlib.Path(out_path).write_text(json.dumps(out, default=str))
                    os._exit(0)   # the flight process dies: no teardown, as a crash

            node.create_timer(0.2, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
            return node

        r = run_ros(mission, spec["bag"], vehicles="mavlink", progress=False,
                    connect=[f"tcp:127.0.0.1:{SITL_PORT_BASE + SITL_PORT_STEP * k}" for k in range(n)],
                    rtf=float(spec.get("speedup", 1)), wall_timeout_s=float(spec["wall_timeout_s"]),
                    clock_period=float(spec.get("clock_period_s", CLOCK_PERIOD_S)),
                    probe=probe, origin=spec.get("origin"))
        out.update(summary=r.summary(), notes=r.notes, final_states=r.final_states,
                   vehicle_status=r.vehicle_status, bridge_stats=r.bridge_stats,
                   autopilot_speed=getattr(r, "autopilot_speed", {}), mission=r.mission.to_dict(),
                   first_following_wall_s=first_following, wall_s=round(time.monotonic() - t_start, 2))
    except Exception as exc:  # noqa: BLE001 - the test reads the error from the result file
        out["error"] = f"{type(exc).__name__}: {exc}"
    finally:
        for p in procs:
            kill(p)
        out["sitl_exit"] = [p.returncode for p in procs]
        pathlib.Path(out_path).write_text(json.dumps(out, default=str))
    return 0


def run_in_netns(spec: dict, out_path: pathlib.Path, timeout_s: float) -> dict:
    """Run :func:`main` in a new loopback-only network namespace; the result dict."""
    spec_path = out_path.with_suffix(".spec.json")
    spec_path.write_text(json.dumps(spec))
    log = open(out_path.with_suffix(".log"), "wb")
    proc = subprocess.Popen(["unshare", "-n", sys.executable, __file__, str(spec_path), str(out_path)],
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    finally:
        log.close()
        pids = out_path.with_suffix(".pids")
        for pid in (pids.read_text().split() if pids.exists() else []):
            try:   # the SITL instances it started, by process id (they outlive a killed flight)
                os.killpg(int(pid), signal.SIGKILL)
            except ProcessLookupError:
                pass
    if not out_path.exists():
        tail = out_path.with_suffix(".log").read_text(errors="replace")[-2000:]
        raise RuntimeError(f"the flight wrote no result (exit {proc.returncode}): {tail}")
    return json.loads(out_path.read_text())


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
