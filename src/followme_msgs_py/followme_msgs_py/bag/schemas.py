"""Message definitions (``ros2msg`` schema text) and RIHS01 type hashes, as rosbag2 stores them.

The schema text follows rosbag2_storage_mcap's ``MessageDefinitionCache::get_full_text``: the root
``.msg`` file verbatim, then every dependency (depth first, each package's dependencies visited in
sorted order, each type once) as ``"\\n" + "=" * 80 + "\\nMSG: pkg/Type\\n" + text``.

Type hashes (``RIHS01_<sha256 hex>``) are read from the ``share/<pkg>/msg/<Type>.json`` type
description files that rosidl generates next to every ``.msg``.
"""
from __future__ import annotations

import functools
import importlib
import json
import os
import re
import sys
from pathlib import Path
from typing import Any

from .errors import BagError

SEPARATOR = "=" * 80
_TYPE_RE = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string".split()
)


def _split_type(msgtype: str) -> tuple[str, str, str]:
    """Split ``pkg/msg/Type`` or ``pkg/Type`` into (pkg, namespace, Type)."""
    m = _TYPE_RE.match(msgtype)
    if not m:
        raise BagError(f"message type {msgtype!r} is not of the form 'pkg/msg/Type'")
    return m.group(1), (m.group(2) or "msg/").rstrip("/"), m.group(3)


def normalize_type(msgtype: str) -> str:
    """Return the canonical ``pkg/msg/Type`` form of ``pkg/Type`` or ``pkg/msg/Type``."""
    pkg, ns, name = _split_type(msgtype)
    return f"{pkg}/{ns}/{name}"


# definitions the ROS wheels lack (tf2_msgs/msg/TFMessage), shipped with this package
SHIPPED_SHARE = Path(__file__).resolve().parent.parent / "data" / "share"


def share_dirs() -> list[Path]:
    """Directories searched for ``<pkg>/msg/*.msg``: AMENT_PREFIX_PATH entries, sys.prefix, then
    the definitions shipped in ``followme_msgs_py/data/share``."""
    dirs = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    dirs.append(Path(sys.prefix) / "share")
    dirs.append(SHIPPED_SHARE)
    return dirs


def _find_file(pkg: str, ns: str, name: str, ext: str) -> Path:
    for d in share_dirs():
        p = d / pkg / ns / f"{name}{ext}"
        if p.is_file():
            return p
    raise BagError(f"no definition file {pkg}/{ns}/{name}{ext} under {[str(d) for d in share_dirs()]}")


@functools.cache
def _msg_text(pkg: str, ns: str, name: str) -> str:
    return _find_file(pkg, ns, name, ".msg").read_text(encoding="utf-8")


def _dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for m in _FIELD_TYPE_RE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)


@functools.cache
def message_definition(msgtype: str) -> str:
    """Full ``ros2msg`` text of ``msgtype`` with all dependencies, exactly as rosbag2 writes it."""
    seen: set[str] = set()

    def recurse(resource: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"recursion too deep resolving the definition of {msgtype}")
        pkg, ns, name = _split_type(resource)
        text = _msg_text(pkg, ns, name)
        out = text
        for dep in _dependencies(text, pkg):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + SEPARATOR + "\nMSG: " + dep + "\n" + recurse(dep, depth - 1)
        return out

    return recurse(msgtype, 50)


@functools.cache
def type_hash(msgtype: str) -> str:
    """RIHS01 type hash string of ``msgtype`` (e.g. ``RIHS01_3cc97d...`` for nav_msgs/msg/Odometry)."""
    full = normalize_type(msgtype)
    pkg, ns, name = _split_type(full)
    path = _find_file(pkg, ns, name, ".json")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        for entry in data["type_hashes"]:
            if entry["type_name"] == full:
                return str(entry["hash_string"])
    except (ValueError, KeyError, TypeError) as exc:
        raise BagError(f"unreadable type description {path}: {exc}") from None
    raise BagError(f"type description {path} has no hash for {full}")


@functools.cache
def get_message(msgtype: str) -> Any:
    """The rclpy message class of ``msgtype`` (``pkg/msg/Type``), imported by name."""
    try:
        # lazy: rosidl loads rclpy; only needed to resolve a message class
        from rosidl_runtime_py.utilities import get_message as _gm  # type: ignore

        return _gm(normalize_type(msgtype))
    except ImportError:
        pass
    except (AttributeError, ModuleNotFoundError, ValueError) as exc:
        raise BagError(f"unknown message type {msgtype!r}: {exc}") from None
    pkg, ns, name = _split_type(msgtype)
    try:
        return getattr(importlib.import_module(f"{pkg}.{ns}"), name)
    except (ImportError, AttributeError) as exc:
        raise BagError(f"unknown message type {msgtype!r}: {exc}") from None


def msgtype_of(msg: Any) -> str:
    """``pkg/msg/Type`` name of an rclpy message instance."""
    mod = type(msg).__module__.split(".")
    if len(mod) < 2:
        raise BagError(f"{type(msg).__name__} is not a ROS message class")
    return f"{mod[0]}/{mod[1]}/{type(msg).__name__}"
