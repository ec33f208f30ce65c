"""A follower waiting for Follow me does not wait for ever: a master silent for
``wait_master_timeout_s`` (its Land lost, or it died before Follow me) → the abort action."""
import numpy as np

from followme_core.messages import TakeOff
from followme_core.protocol import (
    LandNow,
    Received,
    SlaveConfig,
    SlaveMachine,
    SlaveState,
    Tick,
    VehicleReady,
    VehicleState,
)


def _waiting(action="land"):
    s = SlaveMachine(SlaveConfig(uav_id=1, wait_master_timeout_s=30.0, abort_action=action))
    s.handle(VehicleReady(0.0))
    t = TakeOff(sender=0, seq=1, stamp=0.5, origin_lat_deg=39.0, origin_lon_deg=-0.3, formation=1, distance=50.0,
                altitude=20.0, slave_ids=(1,))
    s.handle(Received(0.5, t))
    s.handle(VehicleState(now=5.0, position=np.array([0.0, 0.0, 20.0]), landed=False, armed=True))
    off = s.slot_setpoint().position
    s.handle(VehicleState(now=9.0, position=np.array([off[0], off[1], 20.0]), landed=False, armed=True))
    assert s.state is SlaveState.WAIT_MASTER
    return s


def test_silent_master_in_wait_master_lands_the_follower_after_the_timeout():
    s = _waiting()
    s.handle(Received(10.0, TakeOff(sender=0, seq=2, stamp=10.0, formation=1, distance=50.0, slave_ids=(1,))))
    assert s.next_deadline() <= 40.0 + 1e-5
    assert not any(isinstance(a, LandNow) for a in s.handle(Tick(39.9)))
    out = s.handle(Tick(40.1))
    assert any(isinstance(a, LandNow) for a in out) and s.state is SlaveState.LANDING


def test_hold_keeps_waiting():
    s = _waiting("hold")
    s.handle(Tick(31.0))
    assert s.state is SlaveState.WAIT_MASTER and s.next_deadline() < 32.0  # still sends Ready
