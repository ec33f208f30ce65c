"""The pilot of the master (the paper's MasterRemote) and scripted pilots for tests.

* :class:`StickPilot` replays RC sticks into the master's LOITER at their recorded times, open
  loop, as ArduSim does (zero-order hold between samples).
* :class:`TelemetryPilot` puts the master exactly on the recorded GPS track (interpolated), so
  its path is the real flown path whatever the vehicle model does.
* :func:`scripted_sticks` builds synthetic stick traces: straight legs, yaw-heavy turns, a
  figure-eight and sudden stops (the real trace barely turns: heading 280–306°).
* :func:`with_yaw_turns` adds planned yaw turns to a recorded stick trace (the ``turns`` pilot:
  the real sticks plus eleven 90° turns at 5°/s, alternating, one a minute).

Times are seconds from the pilot's start (the master's *start* in the protocol).  RC is PWM µs in
RCMAP order roll, pitch, throttle, yaw.  Headings are compass radians.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..vehicle import Mode, SwarmModel

NEUTRAL = np.array([1500.0, 1500.0, 1500.0, 1500.0])


@dataclass
class StickPilot:
    """Replays ``rc_pwm`` (k, 4) at times ``rc_t`` (k,) s into vehicle ``index`` in LOITER."""

    rc_t: NDArray[np.float64]
    rc_pwm: NDArray[np.float64]
    index: int = 0
    start_time: float | None = None

    @property
    def duration_s(self) -> float:
        return float(self.rc_t[-1]) if len(self.rc_t) else 0.0

    def start(self, model: SwarmModel, now: float) -> None:
        """Arm the master in LOITER and start the replay clock."""
        self.start_time = now
        model.set_mode(self.index, Mode.LOITER)
        model.arm(self.index)

    def sticks_at(self, t: float) -> NDArray[np.float64]:
        """The PWM held at pilot time ``t`` (neutral before the first sample)."""
        k = int(np.searchsorted(self.rc_t, t, side="right")) - 1
        return NEUTRAL if k < 0 else self.rc_pwm[k]

    def next_change(self, now: float) -> float:
        """Time (s) at which the held stick sample next changes; inf if never."""
        if self.start_time is None:
            return float("inf")
        k = int(np.searchsorted(self.rc_t, now - self.start_time, side="right"))
        return self.start_time + float(self.rc_t[k]) if k < len(self.rc_t) else float("inf")

    def apply(self, model: SwarmModel, now: float) -> None:
        if self.start_time is None:
            return
        model.set_rc(self.index, self.sticks_at(now - self.start_time)[None, :])

    def finished(self, now: float) -> bool:
        return self.start_time is not None and now - self.start_time >= self.duration_s


@dataclass
class TelemetryPilot:
    """Moves vehicle ``index`` along a recorded track: ``t`` (k,) s, ``enu`` (k, 3) m, ``heading``
    (k,) compass rad.  The vehicle model is overridden after every step."""

    t: NDArray[np.float64]
    enu: NDArray[np.float64]
    heading: NDArray[np.float64]
    index: int = 0
    start_time: float | None = None

    def __post_init__(self) -> None:
        self._unwrapped = np.unwrap(np.asarray(self.heading, float))
        self._vel = np.gradient(self.enu, self.t, axis=0) if len(self.t) > 1 else np.zeros_like(self.enu)
        self._rate = np.gradient(self._unwrapped, self.t) if len(self.t) > 1 else np.zeros(len(self.t))

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    def start(self, model: SwarmModel, now: float) -> None:
        self.start_time = now
        model.arm(self.index)

    def state_at(self, tp: float) -> tuple[NDArray, NDArray, float, float]:
        """(position, velocity, heading, yaw_rate) at pilot time ``tp`` s."""
        tt = self.t[0] + tp
        pos = np.array([np.interp(tt, self.t, self.enu[:, j]) for j in range(3)])
        vel = np.array([np.interp(tt, self.t, self._vel[:, j]) for j in range(3)])
        h = float(np.mod(np.interp(tt, self.t, self._unwrapped), 2 * np.pi))
        return pos, vel, h, float(np.interp(tt, self.t, self._rate))

    def apply(self, model: SwarmModel, now: float) -> None:
        """Called after the model stepped: overwrite the master's state with the track's."""
        if self.start_time is None:
            return
        pos, vel, h, rate = self.state_at(now - self.start_time)
        i = self.index
        model.pos[i] = pos
        model.vel[i] = vel
        model.yaw[i] = h
        model.yaw_rate[i] = rate
        airborne = pos[2] > 0.3
        model.landed[i] = not airborne
        if not airborne and now - self.start_time > 5.0:
            model.armed[i] = False

    def finished(self, now: float) -> bool:
        return self.start_time is not None and now - self.start_time >= self.duration_s


def _pwm(roll=0.0, pitch=0.0, throttle=0.0, yaw=0.0) -> NDArray[np.float64]:
    """Stick deflections in [-1, 1] (pitch +1 = forward) to PWM µs (forward pitch is low PWM)."""
    return np.array([1500 + 500 * roll, 1500 - 500 * pitch, 1500 + 500 * throttle, 1500 + 500 * yaw])


CLIMB_S = 10.0  # the scripted pilots' climb at 60 % throttle stick, s


def scripted_sticks(kind: str, duration_s: float = 180.0, rate_hz: float = 5.0
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A synthetic stick trace (times s, PWM (k, 4)): climb for 10 s (to about 12 m, above the
    default 10 m at which Follow me starts), the manoeuvre, then descend.

    ``straight``: forward legs with stops; ``yaw_turns``: forward flight with long yaw-stick
    turns; ``figure_eight``: forward flight with alternating yaw; ``sudden_stop``: full forward
    then neutral sticks (LOITER brakes).
    """
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    rows = np.empty((len(t), 4))
    descend_from = duration_s - 25.0
    for k, tk in enumerate(t):
        if tk < CLIMB_S:
            rows[k] = _pwm(throttle=0.6)
        elif tk >= descend_from:
            rows[k] = _pwm(throttle=-0.6)
        else:
            s = tk - CLIMB_S
            if kind == "straight":
                rows[k] = _pwm(pitch=0.8 if (s % 40.0) < 30.0 else 0.0)
            elif kind == "yaw_turns":
                rows[k] = _pwm(pitch=0.6, yaw=0.15 if (s % 30.0) < 6.0 else 0.0)  # ~160° turns
            elif kind == "figure_eight":
                rows[k] = _pwm(pitch=0.6, yaw=0.1 if (s % 56.0) < 28.0 else -0.1)  # one loop each way
            elif kind == "sudden_stop":
                rows[k] = _pwm(pitch=1.0 if (s % 25.0) < 15.0 else 0.0)
            else:
                raise ValueError(f"unknown scripted pilot '{kind}'")
    return t, rows


@dataclass(frozen=True)
class TurnPlan:
    """Yaw turns a pilot flies on top of a stick trace: ``count`` turns of ``angle_deg``, the first
    at ``first_s`` then one every ``every_s`` (pilot time, s), alternating direction (the first
    clockwise), each wanted at ``rate_dps`` (deg/s, compass, clockwise positive)."""

    count: int = 11
    angle_deg: float = 90.0
    rate_dps: float = 5.0
    first_s: float = 60.0
    every_s: float = 60.0

    def windows(self, pilot_y_rate_dps: float) -> list[tuple[float, float, float]]:
        """(start s, end s, signed stick deflection in [-1, 1]) of each turn, for a vehicle whose
        full yaw stick is ``pilot_y_rate_dps`` (ArduCopter PILOT_Y_RATE).  The pilot wants
        ``rate_dps`` and keeps yawing until the heading has turned ``angle_deg``: where the
        autopilot allows less than the wanted rate, the stick is full and the turn lasts longer."""
        rate = min(self.rate_dps, pilot_y_rate_dps)
        stick = min(1.0, self.rate_dps / pilot_y_rate_dps)
        length = self.angle_deg / rate
        return [(self.first_s + k * self.every_s, self.first_s + k * self.every_s + length,
                 stick if k % 2 == 0 else -stick) for k in range(self.count)]


def with_yaw_turns(rc_t: NDArray[np.float64], rc_pwm: NDArray[np.float64], plan: TurnPlan,
                   pilot_y_rate_dps: float, yaw_dz_us: float = 20.0, yaw_span_us: float = 480.0
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``rc_t`` (k,) s and ``rc_pwm`` (k, 4) µs with the turns of ``plan`` on the yaw channel.

    During a turn the yaw stick is held at the deflection that gives the wanted rate (beyond the
    RC4 dead zone ``yaw_dz_us`` about 1500 µs, ``yaw_span_us`` from there to full stick); the other
    channels keep the recorded sticks.  Rows are added at each turn's start and end (zero-order
    hold, as :class:`StickPilot` replays)."""
    t = np.asarray(rc_t, float)
    pwm = np.asarray(rc_pwm, float)
    windows = plan.windows(pilot_y_rate_dps)
    cuts = np.array([w[i] for w in windows for i in (0, 1)])
    cuts = cuts[cuts <= t[-1]] if len(t) else cuts
    held = np.clip(np.searchsorted(t, cuts, side="right") - 1, 0, max(len(t) - 1, 0))
    tt = np.concatenate([t, cuts])
    rows = np.concatenate([pwm, pwm[held]])
    order = np.argsort(tt, kind="stable")
    tt, rows = tt[order], rows[order].copy()
    for start, end, stick in windows:
        on = (tt >= start) & (tt < end)
        rows[on, 3] = 1500.0 + np.sign(stick) * (yaw_dz_us + abs(stick) * yaw_span_us)
    return tt, rows


@dataclass
class TurningPilot(StickPilot):
    """A :class:`StickPilot` replaying ``base_t``/``base_pwm`` plus the turns of ``plan``.  The
    stick program follows the master's PILOT_Y_RATE (:meth:`set_pilot_y_rate`): a pilot who wants
    90° turns at 5°/s, whatever yaw rate the autopilot allows."""

    base_t: NDArray[np.float64] = None  # type: ignore[assignment]
    base_pwm: NDArray[np.float64] = None  # type: ignore[assignment]
    plan: TurnPlan = TurnPlan()
    pilot_y_rate_dps: float = 202.5

    def __post_init__(self) -> None:
        if self.base_t is None:
            self.base_t, self.base_pwm = self.rc_t, self.rc_pwm
        self.set_pilot_y_rate(self.pilot_y_rate_dps)

    def set_pilot_y_rate(self, dps: float) -> None:
        """The autopilot's full-stick yaw rate changed (deg/s): replan the turns' sticks."""
        self.pilot_y_rate_dps = float(dps)
        self.rc_t, self.rc_pwm = with_yaw_turns(self.base_t, self.base_pwm, self.plan, self.pilot_y_rate_dps)

    def turn_windows(self) -> list[tuple[float, float, float]]:
        """The turns as flown: (start, end, stick) in pilot time (s)."""
        return self.plan.windows(self.pilot_y_rate_dps)
