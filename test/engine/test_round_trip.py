"""Record a flight, analyse its bag, and check σ and ε against a computation of our own from the
raw Odometry messages (decoded by mcap-ros2-support, not by the project's reader), written here
from the paper's equations 1 to 4: no project code is shared between the two sides."""
import math

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from followme_nodes.analysis.compute import analyze_bag
from followme_sim.batch import mission_record, run_batch
from followme_sim.mission import Mission


def odometry_tracks(bag: str, uavs: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (T,), east/north (T, uavs, 2), compass heading of UAV 0 (T,)) from /uav{i}/odom."""
    per: dict[int, list[tuple[float, float, float, float]]] = {i: [] for i in range(uavs)}
    with open(bag, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = [(ch.topic, msg) for _, ch, _, msg in
                   reader.iter_decoded_messages(topics=[f"/uav{i}/odom" for i in range(uavs)])]
    for topic, odom in decoded:
        i = int(topic.split("/")[1][3:])
        p, q = odom.pose.pose.position, odom.pose.pose.orientation
        stamp = odom.header.stamp.sec + odom.header.stamp.nanosec * 1e-9
        yaw_enu = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        per[i].append((stamp, p.x, p.y, math.pi / 2 - yaw_enu))
    arrays = [np.array(sorted(per[i])) for i in range(uavs)]
    n = min(len(a) for a in arrays)
    t = arrays[0][:n, 0]
    assert all(np.array_equal(a[:n, 0], t) for a in arrays)  # the batch engine samples every UAV together
    return t, np.stack([a[:n, 1:3] for a in arrays], axis=1), arrays[0][:n, 3]


def errors_from_equations(pos: np.ndarray, heading: np.ndarray, offsets: np.ndarray) -> tuple[float, float]:
    """Overall σ̄ and ε̄ means: per slave, the time mean of |slot − slave|; then the mean over slaves.
    Slot (eq. 1): offset (x right, y forward) rotated by the master's compass heading h."""
    right = np.stack([np.cos(heading), -np.sin(heading)], axis=1)     # (T, 2)
    forward = np.stack([np.sin(heading), np.cos(heading)], axis=1)
    disp = offsets[None, :, 0, None] * right[:, None] + offsets[None, :, 1, None] * forward[:, None]  # (T, k, 2)
    slaves = pos[:, 1:]
    eps = np.linalg.norm(pos[:, :1] + disp - slaves, axis=2)
    centre = slaves.mean(axis=1, keepdims=True) - disp.mean(axis=1, keepdims=True)
    sigma = np.linalg.norm(centre + disp - slaves, axis=2)
    return float(sigma.mean(axis=0).mean()), float(eps.mean(axis=0).mean())


@pytest.mark.parametrize("kw", [dict(formation="matrix", uavs=5, gps_noise_m=1.0),
                                dict(formation="linear", uavs=4, controller="predictive")])
def test_bag_analysis_matches_errors_computed_from_raw_odometry(tmp_path, kw):
    m = Mission(duration_s=60.0, **kw)
    bag = tmp_path / "rt.mcap"
    result = run_batch(m, bag)
    s = analyze_bag(str(bag)).summary
    t, pos, heading = odometry_tracks(str(bag), m.uavs)
    t0, t1 = result.follow_window_s
    inside = (t - t[0] >= t0) & (t - t[0] <= t1)
    assert inside.sum() > 100
    offsets = np.asarray(mission_record(m, "batch")["offsets"])
    sigma, eps = errors_from_equations(pos[inside], heading[inside], offsets)
    assert eps > 0.1  # a follower always trails its moving slot a little: zero would mean no data
    for got in (s["epsilon"]["mean"], result.errors.epsilon_overall.mean):
        assert got == pytest.approx(eps, rel=0.02)
    for got in (s["sigma"]["mean"], result.errors.sigma_overall.mean):
        assert got == pytest.approx(sigma, rel=0.05, abs=0.01)
    assert s["uavs"] == kw["uavs"] and s["formation"] == kw["formation"]
