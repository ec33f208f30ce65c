"""The ROS runtime every followme node shares: declared parameter tables (:class:`Param`, one
table per node, turned into the core's config dataclass by the node), ros2 param YAML files,
executors, one ``/clock`` subscription per process and the ``main()`` of every node entry point."""
from __future__ import annotations

import fnmatch
import pathlib
import signal
import struct
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import rclpy
import yaml
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock_type import ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.time import Time
from rclpy.time_source import TimeSource
from rosgraph_msgs.msg import Clock

from .env import ensure_localhost_discovery

_NOT_OPTIONAL = object()


@dataclass(frozen=True)
class Param:
    """One node parameter of a declared table: a unit-suffixed ``name`` (``distance_m``,
    ``period_s``, ``rate_hz``), its ``default`` (its type is the parameter's type), and the
    ``description`` that ``ros2 param describe`` shows.

    ``field``: the field of the node's config dataclass this parameter fills (None: the node's
    own, e.g. a timer period).  ``none``: for an optional field, the parameter value that stands
    for None (ROS parameters have no null; say which value in the description).  ``array_of``:
    the element type of a list parameter whose default may be empty (``float``, ``int``, ``str``).
    """

    name: str
    default: Any
    description: str
    field: str | None = None
    none: Any = _NOT_OPTIONAL
    array_of: type | None = None
    read_only: bool = False

    def to_field(self, value: Any) -> Any:
        """Parameter value → config field value."""
        return None if self.none is not _NOT_OPTIONAL and value == self.none else value

    def from_field(self, value: Any) -> Any:
        """Config field value → parameter value (of the parameter's type)."""
        if value is None:
            if self.none is _NOT_OPTIONAL:
                raise ValueError(f"parameter {self.name} has no value for None")
            return self.none
        if self.array_of is not None or isinstance(self.default, list):
            kind = self.array_of or (type(self.default[0]) if self.default else float)
            return [kind(v) for v in value]
        if isinstance(self.default, bool):
            return bool(value)
        if isinstance(self.default, (int, float, str)):
            return type(self.default)(value)
        return value


def config_fields(table: Iterable[Param], values: Mapping[str, Any]) -> dict[str, Any]:
    """The config fields of declared parameter values: ``{field: value}`` for every parameter of
    ``table`` that fills a field (optional fields None where the parameter says so)."""
    return {p.field: p.to_field(values[p.name]) for p in table if p.field is not None}


def parameters_of(table: Iterable[Param], fields: Mapping[str, Any]) -> dict[str, Any]:
    """The other way: parameter values ``{name: value}`` for the config ``fields`` given (only those)."""
    return {p.name: p.from_field(fields[p.field]) for p in table if p.field is not None and p.field in fields}


_ARRAY_TYPES = {float: Parameter.Type.DOUBLE_ARRAY, int: Parameter.Type.INTEGER_ARRAY,
                str: Parameter.Type.STRING_ARRAY, bool: Parameter.Type.BOOL_ARRAY}


def declare_parameters(node, table: Iterable[Param], defaults: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Declare every parameter of ``table`` on ``node`` (with its descriptor) and return their values
    (overrides and params files applied), ``{name: value}``.  ``defaults`` replaces some defaults
    (e.g. a value the node's constructor was given)."""
    values: dict[str, Any] = {}
    for p in table:
        default = p.default if defaults is None else defaults.get(p.name, p.default)
        desc = ParameterDescriptor(description=p.description, read_only=p.read_only)
        if p.array_of is not None:
            kind = _ARRAY_TYPES[p.array_of]
            node.declare_parameter(p.name, kind, desc)
            try:
                _ = node.get_parameter(p.name).value
            except ParameterUninitializedException:  # no override: the (maybe empty) default, typed
                node.set_parameters([Parameter(p.name, kind, [p.array_of(v) for v in default])])
        else:
            node.declare_parameter(p.name, default, desc)  # the type follows the default
        values[p.name] = node.get_parameter(p.name).value
    return values


def table_defaults(table: Iterable[Param]) -> dict[str, Any]:
    """``{name: default}`` of a parameter table."""
    return {p.name: p.default for p in table}


def log_text(logger, level: str, text: str) -> None:
    """Log at a core Log action's level (rclpy wants one severity per call site, hence the branches)."""
    if level == "error":
        logger.error(text)
    elif level in ("warn", "warning"):
        logger.warning(text)
    elif level == "debug":
        logger.debug(text)
    else:
        logger.info(text)


def load_params_file(path: str | pathlib.Path | None) -> dict[str, dict[str, Any]]:
    """Read a ros2 param YAML (``node: ros__parameters: {...}``) into {node pattern: {name: value}}.

    Patterns are what the file says: a node name (``slave``), a fully qualified name
    (``/uav3/slave``), or wildcards (``/**``, ``/uav*/slave``).  Nested dicts become dotted names.
    """
    if not path:
        return {}
    p = pathlib.Path(path)
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except OSError as exc:
        raise OSError(f"cannot read params file {p}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ValueError(f"params file {p} is not YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"params file {p}: expected a mapping of node names")
    out: dict[str, dict[str, Any]] = {}

    def flatten(prefix: str, d: dict, acc: dict) -> None:
        for k, v in d.items():
            key = f"{prefix}{k}"
            if isinstance(v, dict):
                flatten(key + ".", v, acc)
            else:
                acc[key] = v

    def walk(prefix: str, d: dict) -> None:
        for k, v in d.items():
            if not isinstance(v, dict):
                raise ValueError(f"params file {p}: entry {prefix}{k} is not a mapping")
            if "ros__parameters" in v:
                acc: dict[str, Any] = {}
                flatten("", v["ros__parameters"] or {}, acc)
                out[f"{prefix}{k}"] = acc
            else:  # namespace nesting: {uav3: {slave: {ros__parameters: ...}}}
                walk(f"{prefix}{k}/" if prefix or k.startswith("/") else f"/{k}/", v)

    walk("", data)
    return out


def params_for(params: dict[str, dict[str, Any]], node_name: str, namespace: str) -> dict[str, Any]:
    """The parameters a node gets from a loaded params file (wildcards first, exact names last)."""
    fq = f"{namespace.rstrip('/')}/{node_name}" if namespace not in ("", "/") else f"/{node_name}"
    merged: dict[str, Any] = {}
    ordered = sorted(params.items(), key=lambda kv: ("*" not in kv[0], len(kv[0])))
    for pattern, values in ordered:
        pat = pattern.replace("/**", "*")
        if pattern == node_name or pattern == fq or fnmatch.fnmatchcase(fq, pat) or fnmatch.fnmatchcase(node_name, pat):
            merged.update(values)
    return merged


def overrides(values: dict[str, Any]) -> list:
    """{name: value} → rclpy Parameter list for ``parameter_overrides``."""
    return [Parameter(k, value=v) for k, v in values.items()]


def make_executor(context=None, kind: str = "events"):
    """rclpy.experimental.EventsExecutor (default) or the SingleThreadedExecutor."""
    if kind == "events":
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def tear_down(executor: Any, nodes: list, contexts: Sequence[Any]) -> None:
    """Shut the executor down, destroy the in-process nodes, then shut their contexts down.

    The executor goes first: an EventsExecutor keeps every entity of the nodes it spun alive (and
    their DDS endpoints in the graph, transient-local history included) until it is shut down, so
    a flight run twice in one process would otherwise meet the last flight's vehicles.  A node
    already torn down by its context is no error."""
    if executor is not None:
        try:
            executor.shutdown(timeout_sec=5.0)
        except Exception:
            pass
    for nd in nodes:
        try:
            nd.destroy_node()
        except Exception:
            pass
    for c in contexts:
        c.try_shutdown()


def node_main(factory: Callable[..., Any], argv: Iterable[str] | None = None) -> int:
    """Run one node: LOCALHOST discovery, rclpy.init with the ROS args, an EventsExecutor, clean
    shutdown on SIGINT/SIGTERM (the node's ``close()`` runs if it has one)."""
    ensure_localhost_discovery()
    args = list(sys.argv if argv is None else argv)
    ctx = rclpy.Context()
    rclpy.init(args=args, context=ctx)
    node = ex = None
    stop = {"flag": False}

    def on_signal(signum, _frame):
        stop["flag"] = True
        if ctx.ok():
            ctx.try_shutdown()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        node = factory(context=ctx)
        ex = make_executor(ctx)
        ex.add_node(node)
        try:
            while ctx.ok() and not stop["flag"] and not getattr(node, "finished", False):
                ex.spin_once(timeout_sec=0.2)
        except Exception as exc:  # ExternalShutdownException, context invalid on signal
            if not stop["flag"]:
                raise
            del exc
        return 0
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
        tear_down(ex, [] if node is None else [node], [ctx])
        for s, h in old.items():
            signal.signal(s, h)


# --- one /clock subscription for every in-process node ------------------------------------------
class SharedSimTime:
    """One rclpy :class:`~rclpy.time_source.TimeSource` (sim time active, no node of its own) whose
    clocks are the ROS clocks of every in-process node, fed by a single raw ``/clock`` subscription.

    Without it, each node with ``use_sim_time`` subscribes ``/clock`` itself: N deliveries and N
    Python callbacks per clock tick.  Nodes attached here are created with ``use_sim_time:=false``
    (so their own TimeSource never subscribes); :meth:`attach` then hands their clock to this
    source with ROS time active — ``now()`` and sim-time timers behave exactly as with use_sim_time.
    """

    def __init__(self) -> None:
        self._ts = TimeSource()  # no node: no subscription of its own
        self._ts.ros_time_is_active = True
        self._clock_type = ClockType.ROS_TIME
        self._clocks: list = []
        self._sub = None

    def attach(self, node) -> None:
        """Drive ``node``'s clock (a ROS_TIME clock) from this source."""
        clock = node.get_clock()
        self._ts.attach_clock(clock)
        self._clocks.append(clock)

    def subscribe(self, node) -> None:
        """Create the one ``/clock`` subscription, on ``node`` (same QoS as rclpy's TimeSource)."""
        self._sub = node.create_subscription(Clock, "/clock", self._on_clock,
                                             QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
                                             raw=True)

    def _on_clock(self, data: bytes) -> None:
        if len(data) < 12 or data[1] != 1:  # not little-endian CDR: the slow, general path
            self._ts.clock_callback(deserialize_message(data, Clock))
            return
        sec, nsec = struct.unpack_from("<iI", data, 4)
        t = Time(seconds=sec, nanoseconds=nsec, clock_type=self._clock_type)
        self._ts._last_time_set = t  # what rclpy's clock_callback caches for clocks attached later
        for c in self._clocks:
            c.set_ros_time_override(t)
