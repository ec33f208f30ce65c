"""Vehicle commands as ROS services, beside the command topics (as MAVROS and Crazyswarm2 users
call them), with std_srvs types only.

Per vehicle, under ``/uav{id}/``:

====================  ======================  ================================================
service               type                    what it does
====================  ======================  ================================================
``arm``               std_srvs/srv/SetBool    arm (``data: true``) or disarm (``false``)
``takeoff``           std_srvs/srv/Trigger    take off to ``takeoff_altitude_m`` (m above the
                                              origin; the vehicle interface's setting)
``land``              std_srvs/srv/Trigger    land in place
``mode/<name>``       std_srvs/srv/Trigger    switch to a flight mode: ``mode/guided``,
                                              ``mode/loiter``, ``mode/brake``, ``mode/rtl``,
                                              ``mode/land``
====================  ======================  ================================================

The topics ``cmd/arm`` (Bool), ``cmd/takeoff`` (Float64, m), ``cmd/land`` (Empty) and
``cmd/mode`` (String) stay: a topic is fire-and-forget, a service answers.  A vehicle interface
(the simulator, the MAVLink bridge) gives one :class:`VehicleCommands` per vehicle; each handler
returns ``None`` when the command was accepted (carried out by the simulator, sent to the autopilot
by the bridge: ``vehicle_status`` shows the outcome), else the reason it was refused; the response's
``success`` and ``message`` say which.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from . import topics

MODES = ("GUIDED", "LOITER", "BRAKE", "RTL", "LAND")
ARM, TAKEOFF, LAND, MODE = "arm", "takeoff", "land", "mode"

Outcome = str | None  # None: done (or sent to the autopilot); a string: why it was refused


@dataclass(frozen=True)
class VehicleCommands:
    """What one vehicle's interface does for each command service."""

    arm: Callable[[bool], Outcome]
    takeoff: Callable[[], Outcome]
    land: Callable[[], Outcome]
    mode: Callable[[str], Outcome]


def service_names(uav_id: int) -> list[str]:
    """Every command service of ``uav_id`` (absolute names)."""
    u = topics.ns(uav_id)
    return [f"{u}/{ARM}", f"{u}/{TAKEOFF}", f"{u}/{LAND}", *(f"{u}/{MODE}/{m.lower()}" for m in MODES)]


def _answer(response: Any, outcome: Outcome, done: str) -> Any:
    response.success = outcome is None
    response.message = done if outcome is None else outcome
    return response


def create_command_services(node: Any, uav_id: int, commands: VehicleCommands) -> list:
    """The command services of one vehicle on ``node``; returns them (keep them referenced)."""
    from std_srvs.srv import SetBool, Trigger

    u = topics.ns(uav_id)
    made = [
        node.create_service(SetBool, f"{u}/{ARM}", lambda req, res: _answer(
            res, commands.arm(bool(req.data)), "arm accepted" if req.data else "disarm accepted")),
        node.create_service(Trigger, f"{u}/{TAKEOFF}", lambda _req, res: _answer(
            res, commands.takeoff(), "takeoff accepted")),
        node.create_service(Trigger, f"{u}/{LAND}", lambda _req, res: _answer(res, commands.land(), "land accepted")),
    ]
    for mode in MODES:
        made.append(node.create_service(Trigger, f"{u}/{MODE}/{mode.lower()}", lambda _req, res, mode=mode: _answer(
            res, commands.mode(mode), f"mode {mode} accepted")))
    return made
