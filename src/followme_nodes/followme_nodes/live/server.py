"""The live view's Foxglove WebSocket server (foxglove-sdk), bound to 127.0.0.1 unless told otherwise.

Channels (what ``config/foxglove/followme-layout.json`` shows):

=========================  ===========================  ===========================================
topic                      schema                       content
=========================  ===========================  ===========================================
``/tf``                    foxglove.FrameTransforms     ``map`` → ``uav{id}/base_link`` (the poses)
``/followme/vehicles``     foxglove.SceneUpdate         bodies and ``uav{id} state`` labels
``/followme/slots``        foxglove.SceneUpdate         slots of the last Coordinates, error vectors
``/followme/links``        foxglove.SceneUpdate         master → slave lines coloured by loss
``/followme/metrics``      JSON                         σ, ε (mean, max, per slave), link loss
``/followme/states``       JSON                         ``{"uav{id}": protocol state}``
=========================  ===========================  ===========================================

Message log times are the source's time base (sim time for a simulated flight, the bag's log time).
"""
from __future__ import annotations

import threading

import foxglove
from foxglove import channels as fc

from . import scene
from .model import Frame

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765

METRICS_SCHEMA = {
    "type": "object", "title": "followme metrics",
    "properties": {k: {"type": ["number", "null"]} for k in
                   ("t_s", "sigma_mean_m", "sigma_max_m", "epsilon_mean_m", "epsilon_max_m", "loss_mean")},
    "additionalProperties": {"type": "object"},
}
STATES_SCHEMA = {"type": "object", "title": "followme states", "additionalProperties": {"type": "string"}}


class _Subscribed(foxglove.ServerListener):
    """Sets ``event`` at a client's first subscription (the other callbacks: the SDK's no-ops)."""

    def __init__(self, event: threading.Event) -> None:
        self.event = event

    def on_subscribe(self, client: foxglove.websocket.Client, channel: foxglove.websocket.ChannelView) -> None:
        self.event.set()


class LiveServer:
    """A Foxglove WebSocket server and the FollowMe channels; :meth:`publish` sends one frame."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = DEFAULT_HOST, name: str = "followme") -> None:
        """``port`` 0 picks a free one (see :attr:`port`)."""
        self.context = foxglove.Context()
        ctx = self.context
        self.tf = fc.FrameTransformsChannel("/tf", context=ctx)
        self.vehicles = fc.SceneUpdateChannel("/followme/vehicles", context=ctx)
        self.slots = fc.SceneUpdateChannel("/followme/slots", context=ctx)
        self.links = fc.SceneUpdateChannel("/followme/links", context=ctx)
        self.metrics = foxglove.Channel("/followme/metrics", schema=METRICS_SCHEMA, message_encoding="json",
                                        context=ctx)
        self.states = foxglove.Channel("/followme/states", schema=STATES_SCHEMA, message_encoding="json",
                                       context=ctx)
        self.subscribed = threading.Event()  # set once a client subscribes to a channel
        try:
            self._server = foxglove.start_server(name=name, host=host, port=port, context=ctx,
                                                 server_listener=_Subscribed(self.subscribed))
        except Exception as exc:  # the SDK raises its own type for a port in use or a bad address
            raise OSError(f"cannot serve Foxglove on {host}:{port}: {exc}") from None
        self.host = host
        self.frames = 0

    @property
    def port(self) -> int:
        """The TCP port the server listens on."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        """What to open in Foxglove (Open connection → Foxglove WebSocket)."""
        return f"ws://{self.host}:{self.port}"

    def publish(self, frame: Frame, log_time_ns: int | None = None) -> None:
        """Send ``frame`` on every channel, logged at ``log_time_ns`` (default the frame's time)."""
        t = int(frame.t_ns if log_time_ns is None else log_time_ns)
        self.tf.log(scene.transforms(frame), log_time=t)
        self.vehicles.log(scene.vehicles(frame), log_time=t)
        self.slots.log(scene.slots(frame), log_time=t)
        self.links.log(scene.links(frame), log_time=t)
        self.metrics.log(scene.metrics(frame), log_time=t)
        self.states.log(scene.states(frame), log_time=t)
        self.frames += 1

    def close(self) -> None:
        """Stop the server."""
        self._server.stop()

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
