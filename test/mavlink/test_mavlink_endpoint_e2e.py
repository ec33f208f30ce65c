"""End to end with no outside software: the simulated vehicle's MAVLink endpoint (World stepped
here) <-> the bridge state machine over real loopback TCP and UDP."""
from __future__ import annotations

import numpy as np
import pytest

from followme_nodes.mavlink.autopilots import make_core
from followme_nodes.mavlink.common import BridgeConfig, Odom, Rc, Send
from followme_nodes.mavlink.connection import MavlinkLink
from followme_sim.mavlink_endpoint import MavlinkEndpoints
from followme_sim.mission import Mission
from followme_sim.vehicle import Mode
from followme_sim.world import World


class Loop:
    """Steps the world, its endpoints and one bridge on the simulated clock."""

    def __init__(self, world, eps, link, core):
        self.world, self.eps, self.link, self.core = world, eps, link, core
        self.odom = None
        self.rc = None
        self.texts: list[str] = []

    def _do(self, actions):
        for a in actions:
            if isinstance(a, Send):
                self.link.send(a.msg)
            elif isinstance(a, Odom):
                self.odom = a
            elif isinstance(a, Rc):
                self.rc = a
            elif hasattr(a, "text"):
                self.texts.append(a.text)

    def step(self):
        self.world.step()
        self.eps.poll()
        now = self.world.time
        acts = []
        for m in self.link.poll():
            acts += self.core.handle(m, now)
        self._do(acts + self.core.tick(now))

    def do(self, fn, *args):
        self._do(fn(self.world.time, *args))

    def run_until(self, cond, timeout_s):
        end = self.world.time + timeout_s
        while self.world.time < end:
            self.step()
            if cond():
                return
        raise AssertionError(f"timed out after {timeout_s} s; log: {self.texts[-8:]}")


@pytest.mark.parametrize("transport", ["tcp", "udp"])
def test_arm_takeoff_goto_land_disarm_over_loopback(transport):
    world = World(Mission(uavs=2, pilot="straight", dt_s=0.02))
    eps = MavlinkEndpoints(world, transport=transport, base_port=0, prearm_delay_s=3.0, boot_mode_reset_s=2.0)
    link = MavlinkLink(eps.url(1))
    try:
        i = 1
        core = make_core(BridgeConfig(uav_id=1, target_system=eps.vehicles[i].sysid, origin=world.mission.origin))
        loop = Loop(world, eps, link, core)
        loop.run_until(lambda: core.link_ok and loop.odom is not None, 5)
        home = world.model.pos[i].copy()
        assert loop.odom.pos_enu == pytest.approx(tuple(home), abs=0.05)
        loop.do(core.takeoff, 10.0)
        loop.run_until(lambda: core.armed, 40)
        # a careful ground station: no arming attempt before a 3D fix and an EKF using it
        assert world.time >= 3.0 and core.stats["arm_rejected"] == 0
        assert any("waiting for the autopilot's home position" in t for t in loop.texts)
        loop.run_until(lambda: core.phase == "flying", 40)
        assert world.model.mode[i] == Mode.GUIDED and world.model.armed[i]
        loop.run_until(lambda: abs(world.model.pos[i, 2] - 10.0) < 0.2, 15)
        target = home + np.array([30.0, 20.0, 10.0])
        loop.do(core.setpoint, tuple(target), None, None)
        loop.run_until(lambda: np.linalg.norm(np.array(loop.odom.pos_enu) - target) < 0.5, 60)
        assert np.linalg.norm(world.model.pos[i] - target) < 0.6
        assert core.status()["commanding"] and eps.vehicles[i].stats["setpoints"] == 1
        loop.do(core.land)
        loop.run_until(lambda: not world.model.armed[i], 60)
        loop.run_until(lambda: core.phase == "landed", 5)
        st = core.status()
        assert st["armed"] is False and st["landed"] is True and st["link_ok"] is True
        assert world.model.pos[i, 2] == pytest.approx(0.0, abs=0.01)
        assert np.linalg.norm(world.model.pos[i, :2] - target[:2]) < 2.0   # LAND holds roughly in place
        assert core.stats["malformed"] == 0 and core.stats["bad_data"] == 0
    finally:
        link.close()
        eps.close()


def test_master_rc_from_pilot_and_heartbeat_loss_when_the_sim_stops():
    world = World(Mission(uavs=2, pilot="straight", dt_s=0.02))
    eps = MavlinkEndpoints(world, base_port=0, indices=[0])
    link = MavlinkLink(eps.url(0))
    try:
        core = make_core(BridgeConfig(uav_id=0, target_system=1, origin=world.mission.origin))
        loop = Loop(world, eps, link, core)
        loop.run_until(lambda: core.link_ok, 5)
        world.start_pilot()
        loop.run_until(lambda: loop.rc is not None and world.time > 8.0, 15)
        assert loop.rc.buttons[:4] == tuple(int(round(x)) for x in world.model.rc[0])
        assert core.status()["mode"] == "LOITER" and not core.commanding
        # the simulator stops answering: the bridge's clock runs on, the heartbeat is lost
        t = world.time
        core.tick(t + 1.0)
        assert core.link_ok
        acts = core.tick(t + 3.5)
        assert not core.link_ok and any(getattr(a, "fields", {}).get("link_ok") is False for a in acts)
    finally:
        link.close()
        eps.close()


def test_endpoint_ignores_garbage_and_unsupported_commands():
    import socket

    from pymavlink.dialects.v20 import ardupilotmega as mav2
    world = World(Mission(uavs=2, pilot="straight", dt_s=0.02))
    eps = MavlinkEndpoints(world, base_port=0, indices=[1])
    s = socket.create_connection(("127.0.0.1", eps.ports[0]))
    try:
        enc = mav2.MAVLink(None, srcSystem=255, srcComponent=191)
        s.sendall(b"\x00garbage\xff" * 10)
        s.sendall(mav2.MAVLink_command_long_message(2, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0).pack(enc))
        bad_target = mav2.MAVLink_set_position_target_global_int_message(0, 2, 1, 6, 3576, 950000000, 0, 10,
                                                                         0, 0, 0, 0, 0, 0, 0, 0)
        s.sendall(bad_target.pack(enc))
        for _ in range(20):
            world.step()
            eps.poll()
        st = eps.vehicles[0].stats
        assert st["bad"] >= 2 and st["setpoints"] == 0
        s.settimeout(1.0)
        data = s.recv(4096)
        parser = mav2.MAVLink(None)
        parser.robust_parsing = True
        got = [m for m in parser.parse_buffer(data) or []]
        acks = [m for m in got if m.get_type() == "COMMAND_ACK"]
        assert acks and acks[0].command == 31000 and acks[0].result == mav2.MAV_RESULT_UNSUPPORTED
        hb = [m for m in got if m.get_type() == "HEARTBEAT"]
        assert hb and hb[0].autopilot == mav2.MAV_AUTOPILOT_ARDUPILOTMEGA and hb[0].get_srcSystem() == 2
    finally:
        s.close()
        eps.close()
