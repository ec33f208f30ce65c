"""The sim node's radio with the vehicles elsewhere (SITL, hardware) on a paced /clock: a frame
sent between ticks goes on the air at the time between ticks and is delivered when due, not
held to the next tick.  A fake wall clock makes it deterministic."""
from __future__ import annotations

import pytest

pytestmark = pytest.mark.ros


class FakeWall:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _node(ctx, values: dict):
    from followme_msgs_py.ros_runtime import overrides
    from followme_sim.mission import Mission
    from followme_sim.sim_node import SimNode

    return SimNode(mission=Mission(uavs=3), context=ctx,
                   parameter_overrides=overrides({"wait_timeout_s": 0.0, "clock_period_s": 0.1, **values}))


def _started(node, wall: FakeWall) -> list[tuple[str, float]]:
    """Start ``node`` on ``wall`` and tap its deliveries: (topic, time s) of each."""
    got: list[tuple[str, float]] = []
    node._wall = wall
    node.tap = lambda topic, t_ns, _data: got.append((topic, t_ns * 1e-9)) if topic.endswith("protocol_rx") else None
    node._on_timer()          # starts: the wait for the other nodes is over at once
    assert node.started
    return got


def _frame() -> bytes:
    from followme_core.messages import Land
    from followme_msgs_py.bag.cdr import encode_uint8_multiarray
    from followme_msgs_py.codec import encode

    return encode_uint8_multiarray(encode(Land(sender=0, seq=1, stamp=0.1)))


@pytest.fixture
def ctx():
    import rclpy

    c = rclpy.Context()
    rclpy.init(context=c)
    yield c
    c.try_shutdown()


def test_a_frame_sent_between_ticks_arrives_between_ticks(ctx) -> None:
    node = _node(ctx, {"rtf": 1.0, "vehicle_interface": False})
    try:
        assert node.continuous_radio
        wall = FakeWall()
        got = _started(node, wall)
        wall.t += 0.1
        node._on_timer()                      # one tick: sim time 0.1 s
        assert node.world.time == pytest.approx(0.1)
        wall.t += 0.03                        # the master sends 30 ms after that tick
        node._on_tx(0, _frame())
        wall.t += 0.001
        node._on_timer()                      # not time for a tick yet: only the radio runs
        assert node.world.time == pytest.approx(0.1)
        assert sorted(t for t, _ in got) == ["/uav1/protocol_rx", "/uav2/protocol_rx"]
        assert all(0.13 <= t < 0.132 for _, t in got), got
    finally:
        node.destroy_node()


def test_the_medium_time_never_runs_past_the_next_tick(ctx) -> None:
    node = _node(ctx, {"rtf": 1.0, "vehicle_interface": False})
    try:
        wall = FakeWall()
        _started(node, wall)
        wall.t += 5.0                         # a stalled sim: the wall ran far ahead of the clock
        assert node.medium_time() == pytest.approx(node.world.time + node.tick_s)
    finally:
        node.destroy_node()


@pytest.mark.parametrize("values", [{"rtf": 1.0}, {"rtf": 0.0, "vehicle_interface": False}])
def test_simulated_vehicles_or_an_unpaced_clock_keep_the_radio_on_the_steps(ctx, values) -> None:
    """With the world's own vehicles (or no pacing) everything happens at the steps: a frame waits
    for the next step, as in the batch engine."""
    node = _node(ctx, values)
    try:
        assert not node.continuous_radio
        wall = FakeWall()
        got = _started(node, wall)
        node.tick()
        wall.t += 0.03
        node._on_tx(0, _frame())
        if values["rtf"] > 0:
            node._on_timer()                  # paced: not time for a tick yet
        assert got == []
        node.tick()
        assert got and all(t == pytest.approx(node.world.time - node.tick_s + node.mission.dt_s) for _, t in got)
    finally:
        node.destroy_node()
