"""The numba kernel (vehicle/kernels.py) against the numpy reference backend of SwarmModel.

Each scenario flies a numpy and a numba model side by side with identical commands
and compares the complete packed state (every float of every vehicle: position,
velocity, yaw, planner/controller/noise internals; every flag and mode) after
every step.  The kernel is a scalar port doing the same float operations in the
same order; the only differences are the last-ULP rounding of tan/sin/cos/atan2
(numpy's SIMD loops vs libm), which stay below ~1e-13 m over thousands of steps
(the closed loops are contracting).  TOL = 1e-9 is that bound with a wide margin,
and still four orders below anything physical.

Each scenario also asserts that the behaviour it is about actually happened
(lean saturation, brake, touchdown, RTL -> LAND, ...), and ``test_sabotage_is_caught``
re-runs it with one kernel constant changed by 1e-6 (relative) to show that the
comparison fails when the kernel deviates.
"""
from __future__ import annotations

import numpy as np
import pytest

from followme_sim.vehicle import Mode, SwarmModel, load_profile
from followme_sim.vehicle import kernels as K
from followme_sim.vehicle.replay import replay


def test_numba_kernel_is_available():
    """numba is a pinned dependency: without it every comparison below would be meaningless."""
    assert K.AVAILABLE
    assert SwarmModel(2).backend == "numba"

TOL = 1e-9
FLYING = "flying"


def pair(n, **kw):
    return SwarmModel(n, backend="numpy", **kw), SwarmModel(n, backend="numba", **kw)


def compare(a: SwarmModel, b: SwarmModel, where) -> float:
    d = float(np.max(np.abs(a._F - b._F))) if a.n else 0.0
    assert d <= TOL, f"{where}: float state differs by {d:.3g}"
    assert np.array_equal(a._B, b._B), f"{where}: armed/landed/has_yaw differ"
    assert np.array_equal(a._I, b._I), f"{where}: mode/sub differ"
    assert a.time == b.time, where
    return d


def drive(a, b, steps, fn=None, after=None, checks=()):
    """Step both models ``steps`` times; ``fn(m, k)`` commands before step k, ``after(m, k)``
    writes after it (as the telemetry pilot does).  Returns max difference and the set of
    ``checks`` (name, predicate(model)) that held at some step."""
    seen = set()
    worst = 0.0
    for k in range(steps):
        for m in (a, b):
            if fn is not None:
                fn(m, k)
        a.step()
        b.step()
        for m in (a, b):
            if after is not None:
                after(m, k)
        worst = max(worst, compare(a, b, f"step {k}"))
        for name, pred in checks:
            if name not in seen and pred(a):
                seen.add(name)
    return worst, seen


def flying_in(mode, sub=None):
    def pred(m):
        f = m.armed & ~m.landed & (m.mode == int(mode))
        if sub is not None:
            f &= m.sub == sub
        return bool(f.any())
    return pred


class Transitions:
    """Coverage of state changes: touchdowns, disarms, mode changes (per model)."""

    def __init__(self):
        self.prev = {}

    def __call__(self, kind):
        def pred(m):
            key = (id(m), kind)
            cur = {"touchdown": m.landed.copy(), "disarm": m.armed.copy(), "rtl_land": m.mode.copy()}[kind]
            old = self.prev.get(key)
            self.prev[key] = cur
            if old is None:
                return False
            if kind == "touchdown":
                return bool((cur & ~old).any())
            if kind == "disarm":
                return bool((old & ~cur).any())
            return bool(((old == Mode.RTL) & (cur == Mode.LAND)).any())
        return pred


def airborne(n, z=15.0, seed=1, spread=20.0):
    r = np.random.default_rng(seed)
    return np.c_[r.uniform(-spread, spread, (n, 2)), np.full(n, z)]


# ------------------------------------------------------------------------------ scenarios
# Each returns (model kwargs, n, steps, fn, after, checks, sabotage P index)

def sc_guided_pos():
    n = 6
    r = np.random.default_rng(2)
    T = r.uniform(-250, 250, (80, n, 3)) * [1, 1, 0.04] + [0, 0, 18]
    idx = np.arange(n)

    def fn(m, k):
        if k % 60 == 0:
            m.set_position_target(idx, T[k // 60])
        elif k % 60 == 30:   # a subset only, unsorted index
            m.set_position_target([4, 1], T[k // 60, [4, 1]] + 3.0)
    checks = [("guided", flying_in(Mode.GUIDED, 0)), ("lean saturation", lambda m: m._any_lim)]
    return dict(initial_positions=airborne(n)), n, 3000, fn, None, checks, K.P_JERK


def sc_guided_posvel():
    n = 5
    idx = np.arange(n)
    ph = np.linspace(0, 2 * np.pi, n, endpoint=False)

    def fn(m, k):
        t = k * m.dt
        if k < 1500 and k % 5 == 0:      # moving circle with velocity feed-forward
            w = 0.08
            pos = np.c_[60 * np.cos(w * t + ph), 60 * np.sin(w * t + ph), np.full(n, 20.0)]
            vel = np.c_[-60 * w * np.sin(w * t + ph), 60 * w * np.cos(w * t + ph), np.zeros(n)]
            m.set_position_target(idx, pos, vel)
        elif 1500 <= k < 1800:           # silence: the feed-forward times out (GUID_TIMEOUT 3 s)
            pass
        elif k % 50 == 0:                # position-only afterwards
            m.set_position_target(idx, m.tgt + [5.0, -3.0, 0.0])

    def timed_out(m):
        g = (m.mode == Mode.GUIDED) & (np.abs(m.tgt_v).sum(1) > 0)
        return bool((g & (m.time - m.tgt_t > m.guid_timeout)).any())
    checks = [("pos+vel", lambda m: bool(np.abs(m.tgt_v).max() > 1.0)), ("ff timeout", timed_out)]
    return dict(initial_positions=airborne(n)), n, 2600, fn, None, checks, K.P_KP_POS


def sc_guided_yaw():
    n = 4
    r = np.random.default_rng(4)
    T = r.uniform(-150, 150, (40, n, 3)) * [1, 1, 0] + [0, 0, 15]
    Y = r.uniform(0, 2 * np.pi, (40, 2))

    def fn(m, k):
        if k % 80 == 0:
            j = k // 80
            m.set_position_target([0, 1], T[j, :2], yaw=Y[j])          # explicit yaw
            m.set_position_target([2, 3], T[j, 2:])                     # WP_YAW_BEHAVIOR 2: face travel
    checks = [("has_yaw", lambda m: bool(m.has_yaw.any())),
              ("facing", lambda m: bool((~m.has_yaw & (np.hypot(m.vd[:, 0], m.vd[:, 1]) > 1.0)).any())),
              ("yaw wraps", lambda m: bool((np.abs(m.yaw_rate) * m.dt > 0).any() and (m.yaw < 0.05).any()))]
    return dict(initial_positions=airborne(n, spread=5.0), initial_yaw=np.array([0.1, 3.0, 6.2, 1.0])), \
        n, 3200, fn, None, checks, K.P_YAW_P


def sc_takeoff_land():
    n = 4
    p0 = np.c_[np.arange(n) * 10.0, np.zeros(n), np.zeros(n)]
    tr = Transitions()

    def fn(m, k):
        if k == 10:
            m.arm(np.arange(n))
            m.set_mode(np.arange(n), Mode.GUIDED)
        if k == 20:
            m.takeoff([0, 1, 2], np.array([5.0, 10.0, 15.0]))
            m.takeoff(3, 30.0)
        if k == 700:
            m.set_position_target(2, np.array([[80.0, 40.0, 12.0]]))
        if k == 800:
            m.land([0, 1])
        if k == 1100:
            m.land(3)           # from 30 m: LAND_SPEED_HIGH above LAND_ALT_LOW
        if k == 1500:
            m.land(2)
        if k == 2600:           # re-arm and take off again; land() on the ground disarms at once
            m.arm(0)
            m.takeoff(0, 8.0)
            m.land(1)
    checks = [("takeoff", flying_in(Mode.GUIDED, 1)), ("land", flying_in(Mode.LAND)),
              ("touchdown", tr("touchdown")), ("disarm", tr("disarm"))]
    return dict(initial_positions=p0), n, 3200, fn, None, checks, K.P_V_UP


LIFTOFF_US = 1550.0


def sc_loiter_sticks():
    n = 6
    p0 = airborne(n)
    p0[4:, 2] = 0.0                          # two on the ground, armed, in LOITER
    r = np.random.default_rng(5)
    vals = np.array([1000, 1200, 1479, 1485, 1490, 1500, 1510, 1515, 1519, 1521, 1600, 1800, 2000.0])
    R = r.choice(vals, size=(200, n, 4))
    R[::4, :, :2] = 1500.0                   # centred sticks (brake after LOIT_BRK_DELAY)
    R[::3, :, 2] = r.choice([1300.0, 1500.0, 1540.0, 1700.0, 1900.0], size=R[::3, :, 2].shape)
    R[10:14, 0, 2] = 1000.0                  # vehicle 0: throttle down to the ground
    tr = Transitions()

    def fn(m, k):
        if k == 0:
            m.set_mode(np.arange(n), Mode.LOITER)
            m.arm([4, 5])
        if k % 50 == 0:
            m.set_rc(np.arange(n), R[k // 50])
        # LOITER take-off, as pilot.remote.StickPilot does: a direct write into landed
        for i in range(n):
            if m.landed[i] and m.armed[i] and m.rc[i, 2] > LIFTOFF_US:
                m.landed[i] = False

    def in_dz(m):
        dz = (np.abs(m.rc[:, [0, 1, 3]] - 1500.0) <= 20.0) & (m.rc[:, [0, 1, 3]] != 1500.0)
        return bool(dz.any())
    checks = [("loiter", flying_in(Mode.LOITER)), ("brake", lambda m: bool((m._brk_acc > 0).any())),
              ("deadzone", in_dz), ("lean saturation", lambda m: m._any_lim),
              ("touchdown", tr("touchdown")),
              ("liftoff", lambda m: bool((~m.landed[4:]).all()))]
    return dict(initial_positions=p0), n, 4000, fn, None, checks, K.P_TC_ALPHA


def sc_brake_hold():
    n = 4
    p0 = airborne(n)
    r = np.random.default_rng(6)
    v0 = np.c_[r.uniform(-9, 9, (n, 2)), r.uniform(-1, 1, n)]

    def fn(m, k):
        if k == 0:
            m.vel[:] = v0           # start fast, then BRAKE
            m.hold(np.arange(n))
        if k == 600:
            m.set_mode(1, Mode.STABILIZE)   # grouped with BRAKE (hold)
            m.set_mode(2, Mode.ALT_HOLD)
            m.vel[[1, 2]] += [[4.0, -3.0, 0.5], [-6.0, 2.0, -0.5]]
        if k == 650:
            m.set_position_target(np.arange(n), np.zeros((n, 3)))   # ignored: not GUIDED
    checks = [("brake", flying_in(Mode.BRAKE)), ("stabilize", flying_in(Mode.STABILIZE)),
              ("alt_hold", flying_in(Mode.ALT_HOLD)), ("lean saturation", lambda m: m._any_lim)]
    return dict(initial_positions=p0), n, 1500, fn, None, checks, K.P_JERK


def sc_rtl():
    n = 4
    p0 = airborne(n, z=15.0)
    p0[3, 2] = 6.0               # below RTL_ALT - 0.5: climbs before returning
    tr = Transitions()
    away = np.array([[150.0, 40, 20], [-80, 120, 15], [30, -60, 25], [60, 60, 6.0]])

    def fn(m, k):
        if k == 0:
            m.set_position_target(np.arange(n), away)
        if k == 900:
            m.set_mode(np.arange(n), Mode.RTL)
    checks = [("rtl", flying_in(Mode.RTL)), ("rtl climbing", lambda m: bool(
                  flying_in(Mode.RTL)(m) and (m.pos[:, 2] < m.rtl_alt - 0.5)[m.mode == Mode.RTL].any())),
              ("rtl -> land", tr("rtl_land")), ("disarm", tr("disarm"))]
    return dict(initial_positions=p0), n, 4200, fn, None, checks, K.P_RTL_ALT


def _mode_switch_fn(n, seed):
    r = np.random.default_rng(seed)
    plan = {}
    for k in range(100, 3400, 150):
        i = int(r.integers(n))
        plan.setdefault(k, []).append((i, int(r.integers(8))))
    T = r.uniform(-120, 120, (40, n, 3)) * [1, 1, 0.05] + [0, 0, 15]
    S = r.choice([1000.0, 1500.0, 1510.0, 1700.0, 2000.0], size=(40, n, 4))

    def fn(m, k):
        if k % 40 == 0:
            j = (k // 40) % 40
            m.set_position_target(np.arange(n), T[j])      # only GUIDED vehicles take it
            m.set_rc(np.arange(n), S[j])
        for i, what in plan.get(k, []):
            if what == 0:
                m.set_mode(i, Mode.GUIDED)
            elif what == 1:
                m.set_mode(i, Mode.LOITER)
            elif what == 2:
                m.hold(i)
            elif what == 3:
                m.land(i)
            elif what == 4:
                m.set_mode(i, Mode.RTL)
            elif what == 5:
                m.set_mode(i, Mode.STABILIZE)
            elif what == 6 and m.pos[i, 2] > 3.0:
                m.disarm(i)            # motors off in the air: falls
            else:
                m.arm(i)
                m.takeoff(i, 12.0)
    return fn


@pytest.fixture(params=["arducopter-4.7", "arducopter-3.5"])
def profile_name(request):
    return request.param


def sc_mode_switches(profile="arducopter-4.7"):
    n = 5
    tr = Transitions()
    checks = [("guided", flying_in(Mode.GUIDED, 0)), ("loiter", flying_in(Mode.LOITER)),
              ("brake", flying_in(Mode.BRAKE)), ("land", flying_in(Mode.LAND)),
              ("fall", lambda m: bool((~m.armed & ~m.landed).any())), ("touchdown", tr("touchdown"))]
    return dict(initial_positions=airborne(n), profile=load_profile(profile)), n, 3500, \
        _mode_switch_fn(n, 7), None, checks, K.P_KP_VEL


def sc_wpnav35_legs():
    n = 4
    periods = [12, 50, 100, 25]   # steps between targets: T = 0.25, 1, 2, 0.5 s

    def fn(m, k):
        t = k * m.dt
        if k == 2500:
            m.pos[2, 0] += 80.0      # external write: far beyond the 3.5 leash from its target
        for i, T in enumerate(periods):
            if k % T == 0 and not (1200 <= k < 1400 and i == 1):   # vehicle 1 pauses > 1 s: stopping point
                x = 5.0 * t if k < 2000 else 5.0 * 40 - 3.0 * (t - 40)
                p = np.array([[x, 30.0 * i + (0.0 if k < 1000 else 0.3 * (t - 20)), 15.0]])
                if i == 3:
                    m.set_position_target(i, p, np.array([[5.0, 0.0, 0.0]]))   # 3.5 position + velocity
                else:
                    m.set_position_target(i, p)
    checks = [("guided", flying_in(Mode.GUIDED, 0)),
              ("leg reached", lambda m: bool((m._tdes >= m._L - 1e-12).any() and (m._L > 0.1).any())),
              ("leash clamp", lambda m: bool((np.hypot(*(m.pd - m.pos[:, :2]).T) > m.leash).any())),
              ("position + velocity", lambda m: bool(m.sub[3] == K.SUB_POSVEL and m.mode[3] == Mode.GUIDED))]
    p0 = np.c_[np.zeros(n), 30.0 * np.arange(n), np.full(n, 15.0)]
    return dict(initial_positions=p0, profile=load_profile("arducopter-3.5")), n, 3000, fn, None, checks, K.P_V_MAX


NOISE_CASES = {
    "gps": (dict(gps_noise_std_m=1.5), K.P_GPS_C),
    "gust": (dict(wind_gust_std_mps=2.0, wind_gust_tau_s=3.0), K.P_GUST_C),
    "gps+wind+gust": (dict(gps_noise_std_m=0.8, wind_enu_mps=np.array([4.0, -2.0, 0.0]), wind_gust_std_mps=1.5),
                      K.P_GPS_PHI),
    "constant wind (n,3)": (dict(wind_enu_mps=np.c_[np.linspace(-5, 5, 5), np.ones(5), np.zeros(5)]), K.P_C2),
}


def sc_noise(case="gps+wind+gust"):
    n = 5
    kw, sab = NOISE_CASES[case]
    r = np.random.default_rng(8)
    T = r.uniform(-100, 100, (60, n, 3)) * [1, 1, 0] + [0, 0, 15]

    def fn(m, k):
        if k == 0:
            m.set_mode(4, Mode.LOITER)
            m.set_rc(4, np.array([[1700.0, 1400.0, 1500.0, 1600.0]]))
        if k == 1200:
            m.set_rc(4, np.array([[1500.0, 1500.0, 1500.0, 1500.0]]))
        if k % 50 == 0:
            m.set_position_target(np.arange(4), T[k // 50, :4])
        if k == 1500:
            m.hold(0)
            m.land(1)
    checks = [("noise or wind", lambda m: bool(np.abs(m._noise).max() > 0 or np.abs(m._w).max() > 0))]
    return dict(initial_positions=airborne(n), seed=11, **kw), n, 2000, fn, None, checks, sab


def sc_external_writes():
    """Vehicle 0's state overwritten after every step (pilot.remote.TelemetryPilot); the
    others follow it in GUIDED; it lands on the track at the end."""
    n = 4

    def track(t):
        z = 15.0 if t < 40 else max(15.0 - 2.0 * (t - 40), 0.0)
        return np.array([3.0 * t, 20 * np.sin(0.05 * t), z]), np.array([3.0, np.cos(0.05 * t), 0.0])

    def after(m, k):
        p, v = track(m.time)
        m.pos[0] = p
        m.vel[0] = v
        m.yaw[0] = (0.3 * m.time) % (2 * np.pi)
        m.yaw_rate[0] = 0.3
        m.landed[0] = not p[2] > 0.3
        if not p[2] > 0.3:
            m.armed[0] = False

    def fn(m, k):
        if k % 10 == 0:
            m.set_position_target([1, 2, 3], m.pos[0] + np.array([[-10.0, 0, 0], [0, -10, 0], [-10, -10, 0]]))
    checks = [("master landed", lambda m: bool(m.landed[0]))]
    return dict(initial_positions=airborne(n)), n, 2600, fn, after, checks, K.P_KP_POS


SCENARIOS = {
    "guided_pos": sc_guided_pos,
    "guided_posvel": sc_guided_posvel,
    "guided_yaw": sc_guided_yaw,
    "takeoff_land": sc_takeoff_land,
    "loiter_sticks": sc_loiter_sticks,
    "brake_hold": sc_brake_hold,
    "rtl": sc_rtl,
    "mode_switches_47": lambda: sc_mode_switches("arducopter-4.7"),
    "mode_switches_35": lambda: sc_mode_switches("arducopter-3.5"),
    "wpnav35_legs": sc_wpnav35_legs,
    **{f"noise_{c}": (lambda c=c: sc_noise(c)) for c in NOISE_CASES},
    "external_writes": sc_external_writes,
}


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_numba_matches_numpy(name):
    kw, n, steps, fn, after, checks, _ = SCENARIOS[name]()
    a, b = pair(n, **kw)
    assert a.backend == "numpy" and b.backend == "numba"
    worst, seen = drive(a, b, steps, fn, after, checks)
    missing = {c for c, _ in checks} - seen
    assert not missing, f"scenario did not exercise: {missing}"
    assert worst <= TOL


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_sabotage_is_caught(name):
    """The same scenario with one kernel constant off by 1e-6 (relative) must fail the comparison."""
    kw, n, steps, fn, after, checks, sab = SCENARIOS[name]()
    a, b = pair(n, **kw)
    b._P[sab] *= 1.0 + 1e-6
    with pytest.raises(AssertionError, match="differ"):
        drive(a, b, steps, fn, after)


def test_batched_steps_and_chunked_draws():
    """step(k) in one kernel call (random draws buffered in chunks) equals k single steps,
    and the numpy backend's k steps."""
    n = 50
    kw = dict(initial_positions=airborne(n, spread=100.0), gps_noise_std_m=1.0, wind_gust_std_mps=1.0, seed=3)
    a, b = pair(n, **kw)
    c = SwarmModel(n, backend="numba", **kw)
    assert b._R_steps < 1000          # forces several chunks per call below
    tg = airborne(n, seed=9, spread=200.0)
    for m in (a, b, c):
        m.set_position_target(np.arange(n), tg)
    for k in (1, 7, 1000, 333):
        a.step(k)
        b.step(k)
        for _ in range(k):
            c.step()
        compare(a, b, f"batch {k}")
        assert np.array_equal(b._F, c._F) and b.time == c.time


def test_gps_only_batched_draws():
    n = 7
    kw = dict(initial_positions=airborne(n), gps_noise_std_m=2.0, seed=5)
    a, b = pair(n, **kw)
    a.step(500)
    b.step(500)
    compare(a, b, "gps batch")
    assert np.abs(a.measured_pos() - b.measured_pos()).max() <= TOL


REPLAYS = [("arducopter-sitl", "C_posvel_T1", "arducopter-4.7", None),
           ("arducopter-sitl-3.5.7", "B_posonly_T0.25", "arducopter-3.5", None),
           ("arducopter-sitl", "D_loiter_rc_neutral_LOITSPEED500", "arducopter-4.7", {"LOIT_SPEED": 500.0})]


@pytest.mark.parametrize("dirname,name,profile,ov", REPLAYS)
def test_calibration_replays_agree(monkeypatch, dirname, name, profile, ov):
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "data" / dirname / f"{name}.csv.gz"
    out = {}
    for be in ("numpy", "numba"):
        monkeypatch.setenv("FOLLOWME_VEHICLE_BACKEND", be)
        out[be] = replay(str(path), load_profile(profile, ov))
    for key in ("model_pos", "model_vel", "model_yaw"):
        d = np.abs(out["numpy"][key] - out["numba"][key]).max()
        assert d <= TOL, (key, d)


def test_backend_selection_and_views(monkeypatch):
    monkeypatch.delenv("FOLLOWME_VEHICLE_BACKEND", raising=False)
    assert SwarmModel(2).backend == "numba"            # auto, numba importable
    monkeypatch.setenv("FOLLOWME_VEHICLE_BACKEND", "numpy")
    assert SwarmModel(2).backend == "numpy"
    assert SwarmModel(2, backend="numba").backend == "numba"   # explicit wins over the variable
    with pytest.raises(ValueError):
        SwarmModel(2, backend="cuda")
    m = SwarmModel(3, backend="numba", initial_positions=airborne(3))
    # public arrays are plain writable ndarrays sharing memory with the kernel's state
    for name in ("pos", "vel", "yaw", "yaw_rate", "armed", "landed", "mode"):
        arr = getattr(m, name)
        assert isinstance(arr, np.ndarray) and arr.flags.writeable
        assert np.shares_memory(arr, m._F) or np.shares_memory(arr, m._B) or np.shares_memory(arr, m._I)
    # rebinding copies into the view: the kernel still sees it
    m.pos = np.c_[np.zeros((3, 2)), np.full(3, 40.0)]
    m.step()
    assert np.all(m.pos[:, 2] > 39.0) and np.shares_memory(m.pos, m._F)


@pytest.mark.parametrize("profile", ["arducopter-4.7", "arducopter-3.5"])
def test_set_position_target_edge_cases(profile):
    """The compiled set_position_target against the numpy one: index forms, repeated indices
    (3.5 legs computed from the pre-call state), non-GUIDED vehicles skipped, yaw wrapping,
    takeoff sub-mode cleared."""
    n = 5
    a, b = pair(n, initial_positions=airborne(n), profile=load_profile(profile))
    calls = [
        (np.arange(n), airborne(n, seed=3, spread=80.0), None, None),
        (2, np.array([10.0, 20.0, 30.0]), np.array([1.0, 0.0, 0.0]), np.array([7.0])),
        (-1, [[5.0, 5.0, 15.0]], None, [-1.0]),
        (slice(1, 4), airborne(3, seed=4), airborne(3, seed=5) * 0.1, np.array([0.0, 6.5, -7.0])),
        ([3, 3, 1], np.array([[1.0, 2, 15], [40, -40, 20], [0, 0, 15]]), None, None),   # repeated index
        ([0, 4], np.zeros((2, 3)), None, None),
    ]
    for j, (idx, p, v, y) in enumerate(calls):
        if j == 4:
            for m in (a, b):
                m.hold(0)                 # vehicle 0 not GUIDED: skipped below
                m.takeoff(4, 25.0)        # takeoff sub-mode, cleared by a position target
        for m in (a, b):
            m.set_position_target(idx, p, v, y)
        compare(a, b, f"call {j}")
        for _ in range(60):
            a.step()
            b.step()
        compare(a, b, f"after call {j}")
    assert b.mode[0] == Mode.BRAKE and b.sub[4] == 0


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_copy_keeps_views_bound(backend):
    import copy
    import pickle
    m = SwarmModel(3, backend=backend, initial_positions=airborne(3), gps_noise_std_m=0.5, wind_gust_std_mps=1.0)
    m.set_position_target(np.arange(3), airborne(3, seed=7, spread=60.0))
    m.step(20)
    copies = [copy.deepcopy(m), pickle.loads(pickle.dumps(m))]
    m.step(50)
    for c in copies:
        assert np.shares_memory(c.pos, c._F) and np.shares_memory(c._gps.proc.x, c._F)
        c.step(50)
        assert np.array_equal(c._F, m._F) and c.time == m.time
