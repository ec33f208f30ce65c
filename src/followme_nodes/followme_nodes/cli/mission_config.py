"""A whole mission in one YAML file: ``followme fly --config mission.yaml`` and ``--print-config``.

The file groups the mission flags of ``followme fly`` by what they describe::

    formation: {kind: matrix, uavs: 9, distance_m: 75.0, custom_file: null, start_layout: formation,
                changes: ["120:matrix:50"], late_slaves: ["4@60"]}
    protocol:  {period_s: 1.0, status_period_s: null}
    law:       {controller: paper, governor: false, lead_time_s: 0.0, separation_fraction: null}
    radio:     {loss: wifi_5ghz, extra_latency_s: 0.0}
    pilot:     {kind: sticks, trace: null, duration_s: null}
    vehicles:  {firmware: arducopter-4.7, altitude_m: 20.0, speed_mps: null, gps_noise_m: 0.0}
    simulation: {dt_s: 0.02, telemetry_hz: null, record_rate_hz: null, stop_on_collision: false}
    seed: 1

Units are in the key names (m, s, m/s, Hz).  Every key is optional (a missing one keeps the flag's
default); flags given on the command line win over the file.  Relative paths (``trace``,
``custom_file``) are relative to the file's folder.  ``--print-config`` writes every key, paths
made absolute, so its output flies the same mission from anywhere.
"""
from __future__ import annotations

import argparse
import os
import pathlib
from typing import Any

import yaml

from . import UserError

# (section, key) -> the `followme fly` argument's dest; section None: a top-level key
LAYOUT: dict[tuple[str | None, str], str] = {
    ("formation", "kind"): "formation", ("formation", "uavs"): "uavs", ("formation", "distance_m"): "distance",
    ("formation", "custom_file"): "custom_formation", ("formation", "start_layout"): "start_layout",
    ("formation", "changes"): "reform", ("formation", "late_slaves"): "late_slave",
    ("protocol", "period_s"): "period", ("protocol", "status_period_s"): "status_period",
    ("law", "separation_fraction"): "separation_guard",
    ("law", "controller"): "controller", ("law", "governor"): "governor", ("law", "lead_time_s"): "lead_time",
    ("radio", "loss"): "loss", ("radio", "extra_latency_s"): "extra_latency",
    ("pilot", "kind"): "pilot", ("pilot", "trace"): "trace", ("pilot", "duration_s"): "duration",
    ("vehicles", "firmware"): "firmware", ("vehicles", "altitude_m"): "altitude", ("vehicles", "speed_mps"): "speed",
    ("vehicles", "gps_noise_m"): "gps_noise",
    ("simulation", "dt_s"): "dt", ("simulation", "telemetry_hz"): "telemetry_hz",
    ("simulation", "record_rate_hz"): "record_rate", ("simulation", "stop_on_collision"): "stop_on_collision",
    (None, "seed"): "seed",
}
PATH_DESTS = ("trace", "custom_formation")
HEADER = ("# followme mission: fly it with `followme fly --config FILE` (flags on the command line win).\n"
          "# Units in the key names: m, s, m/s, Hz.  Written by `followme fly --print-config`.\n")


def _actions(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    return {a.dest: a for a in parser._actions}


def _convert(path: pathlib.Path, where: str, value: Any, action: argparse.Action) -> Any:
    """A file value as the flag would have parsed it (type, choices); None keeps None."""
    if value is None:
        return None
    if isinstance(action, argparse._StoreTrueAction):
        if not isinstance(value, bool):
            raise UserError(f"{path}: {where} must be true or false, got {value!r}")
        return value
    if isinstance(action, argparse._AppendAction):  # a repeatable flag: a list of what each one takes
        if not isinstance(value, list) or any(isinstance(v, (dict, list)) for v in value):
            raise UserError(f"{path}: {where} must be a list of values, got {value!r}")
        return [str(v) for v in value]
    if isinstance(value, (dict, list)) or isinstance(value, bool):
        raise UserError(f"{path}: {where} must be a single value, got {value!r}")
    if action.type is not None:
        try:
            if action.type is int and isinstance(value, float) and value != int(value):
                raise ValueError
            value = action.type(value)
        except (TypeError, ValueError):
            raise UserError(f"{path}: {where} must be a {action.type.__name__}, got {value!r}") from None
    else:
        value = str(value)
    if action.choices is not None and value not in action.choices:
        raise UserError(f"{path}: {where} must be one of {', '.join(map(str, action.choices))}, got {value!r}")
    return value


def load(path_text: str, parser: argparse.ArgumentParser) -> dict[str, Any]:
    """{fly dest: value} from a mission file, checked against ``parser``'s own arguments."""
    path = pathlib.Path(path_text)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise UserError(f"cannot read mission file {path}: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise UserError(f"mission file {path} is not valid YAML{where}: {getattr(exc, 'problem', exc)}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise UserError(f"{path}: a mission file is a mapping of sections ({', '.join(_sections())})")
    actions = _actions(parser)
    out: dict[str, Any] = {}
    for top, body in data.items():
        if (None, top) in LAYOUT:
            dest = LAYOUT[(None, top)]
            out[dest] = _convert(path, str(top), body, actions[dest])
            continue
        if top not in _sections():
            raise UserError(f"{path}: unknown section '{top}' (sections: {', '.join(_sections())})")
        if body is None:
            continue
        if not isinstance(body, dict):
            raise UserError(f"{path}: section '{top}' must be a mapping")
        for key, value in body.items():
            dest = LAYOUT.get((top, key))
            if dest is None:
                known = ", ".join(k for s, k in LAYOUT if s == top)
                raise UserError(f"{path}: unknown key '{top}.{key}' (keys of {top}: {known})")
            value = _convert(path, f"{top}.{key}", value, actions[dest])
            if dest in PATH_DESTS and value is not None and not os.path.isabs(value):
                value = str((path.parent / value).resolve())
            out[dest] = value
    return out


def _sections() -> list[str]:
    return list(dict.fromkeys(s for s, _k in LAYOUT if s is not None))


def dump(args: argparse.Namespace) -> str:
    """The mission file of ``args`` (every key; paths absolute)."""
    doc: dict[str, Any] = {}
    for (section, key), dest in LAYOUT.items():
        value = getattr(args, dest)
        if dest in PATH_DESTS and value is not None:
            value = str(pathlib.Path(value).resolve())
        if section is None:
            doc[key] = value
        else:
            doc.setdefault(section, {})[key] = value
    return HEADER + yaml.safe_dump(doc, sort_keys=False, default_flow_style=False, allow_unicode=True)
