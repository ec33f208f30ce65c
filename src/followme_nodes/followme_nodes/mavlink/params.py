"""Set autopilot parameters and read each one back, as a careful ground station does.

:class:`ParamSync` is pure: :meth:`~ParamSync.request` starts a job, :meth:`~ParamSync.on_value`
takes a PARAM_VALUE and :meth:`~ParamSync.tick` the clock; each returns the MAVLink messages to
send.  Every parameter goes through ``set`` (PARAM_SET, resent until a PARAM_VALUE of that name
arrives) then ``read`` (PARAM_REQUEST_READ, resent until it answers) and ends ``ok`` (the value
read back equals the one asked for), ``mismatch`` (it does not: the autopilot clipped or refused
it) or ``no_answer`` (no PARAM_VALUE after every attempt: a name this firmware does not know).
Values are in the firmware's own units (cm/s for WPNAV_SPEED).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav2

REL_TOLERANCE = 1e-5   # PARAM_VALUE carries a float32


@dataclass
class _Job:
    name: str
    want: float
    state: str = "set"          # set -> read -> ok | mismatch | no_answer
    next_t: float = -math.inf
    attempts_left: int = 0
    got: float | None = None
    resets: int = 0             # a read-back that differs is set once more (a lost PARAM_SET)


def same_value(a: float, b: float) -> bool:
    """Equal within float32 precision."""
    return abs(a - b) <= REL_TOLERANCE * max(1.0, abs(a), abs(b))


class ParamSync:
    """Parameter jobs of one autopilot (see the module doc)."""

    def __init__(self, target_system: int, retry_s: float = 1.0, attempts: int = 5) -> None:
        self.target_system = int(target_system)
        self.target_component = 1
        self.retry_s = float(retry_s)
        self.attempts = int(attempts)
        self.jobs: dict[str, _Job] = {}

    def request(self, now: float, values: dict[str, float]) -> list[Any]:
        """Start setting ``values`` ({name: value}); returns the first PARAM_SETs."""
        for name, value in values.items():
            if len(name) > 16 or not name:
                raise ValueError(f"parameter name {name!r} is not 1..16 characters")
            self.jobs[name] = _Job(name, float(value), attempts_left=self.attempts)
        return self.tick(now)

    def _msg(self, job: _Job) -> Any:
        pid = job.name.encode()
        if job.state == "set":
            return mav2.MAVLink_param_set_message(self.target_system, self.target_component, pid, job.want,
                                                  mav2.MAV_PARAM_TYPE_REAL32)
        return mav2.MAVLink_param_request_read_message(self.target_system, self.target_component, pid, -1)

    def tick(self, now: float) -> list[Any]:
        out = []
        for job in self.jobs.values():
            if job.state not in ("set", "read") or now < job.next_t:
                continue
            if job.attempts_left <= 0:
                job.state = "no_answer"
                continue
            job.attempts_left -= 1
            job.next_t = now + self.retry_s
            out.append(self._msg(job))
        return out

    def on_value(self, m: Any, now: float) -> list[Any]:
        """A PARAM_VALUE (the answer to a set or a read, or part of a full list)."""
        name = m.param_id
        if isinstance(name, bytes):
            name = name.decode("ascii", "replace")
        job = self.jobs.get(name.rstrip("\x00"))
        if job is None or job.state not in ("set", "read"):
            return []
        job.got = float(m.param_value)
        if job.state == "set":   # the autopilot stored something: now read it back on its own
            job.state, job.attempts_left, job.next_t = "read", self.attempts, -math.inf
            return self.tick(now)
        if same_value(job.got, job.want):
            job.state = "ok"
        elif job.resets < 1:
            job.resets += 1
            job.state, job.attempts_left, job.next_t = "set", self.attempts, -math.inf
            return self.tick(now)
        else:
            job.state = "mismatch"
        return []

    @property
    def done(self) -> bool:
        return all(j.state not in ("set", "read") for j in self.jobs.values())

    @property
    def state(self) -> str:
        """'' (nothing asked), pending, ok, or failed (a mismatch or an unanswered parameter)."""
        if not self.jobs:
            return ""
        if not self.done:
            return "pending"
        return "ok" if all(j.state == "ok" for j in self.jobs.values()) else "failed"

    def problems(self) -> list[str]:
        """One text per parameter that did not end ok."""
        out = []
        for j in self.jobs.values():
            if j.state == "mismatch":
                out.append(f"{j.name} set to {j.want:g} but reads back {j.got:g}")
            elif j.state == "no_answer":
                out.append(f"{j.name}: no answer after {self.attempts} attempts (unknown to this firmware?)")
        return out


__all__ = ["ParamSync", "same_value"]
