"""A minimal Foxglove WebSocket client for the tests (the protocol foxglove-sdk serves: JSON
``serverInfo``/``advertise``/``subscribe`` text frames, binary message data = opcode 1, u32
subscription id, u64 log time ns, payload), decoding protobuf channels from their advertised
FileDescriptorSet and JSON channels as JSON."""
from __future__ import annotations

import asyncio
import base64
import json
import struct
import time

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def protobuf_class(schema_name: str, schema_b64: str):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(schema_b64))
    pool = descriptor_pool.DescriptorPool()
    pending = list(fds.file)
    while pending:  # add each file after its dependencies
        left = []
        for f in pending:
            try:
                pool.Add(f)
            except TypeError:
                left.append(f)
        if len(left) == len(pending):
            raise AssertionError(f"unresolvable descriptors for {schema_name}")
        pending = left
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


async def collect(url: str, topics: list[str], until, timeout_s: float = 60.0) -> dict:
    """Connect, subscribe ``topics`` (each must be advertised), decode messages into
    ``{"server": serverInfo, "subprotocol": str, topic: [(log_time_ns, decoded), ...]}`` until
    ``until(result)`` is true, the server closes, or ``timeout_s``."""
    import websockets

    out: dict = {t: [] for t in topics}
    deadline = time.monotonic() + timeout_s
    async with websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None) as ws:
        out["subprotocol"] = ws.subprotocol
        channels: dict[str, dict] = {}
        subs: dict[int, tuple[str, object]] = {}
        while time.monotonic() < deadline:
            try:
                raw = await asyncio.wait_for(ws.recv(), max(0.1, deadline - time.monotonic()))
            except (TimeoutError, websockets.ConnectionClosed):
                break
            if isinstance(raw, str):
                msg = json.loads(raw)
                if msg["op"] == "serverInfo":
                    out["server"] = msg
                elif msg["op"] == "advertise":
                    for ch in msg["channels"]:
                        channels[ch["topic"]] = ch
                    if not subs and all(t in channels for t in topics):
                        req = []
                        for k, t in enumerate(topics):
                            ch = channels[t]
                            dec = (protobuf_class(ch["schemaName"], ch["schema"]) if ch["encoding"] == "protobuf"
                                   else None)
                            subs[k + 1] = (t, dec)
                            req.append({"id": k + 1, "channelId": ch["id"]})
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": req}))
                continue
            if raw[0] != 1:
                continue
            sub_id, log_ns = struct.unpack_from("<IQ", raw, 1)
            topic, dec = subs[sub_id]
            payload = bytes(raw[13:])
            out[topic].append((log_ns, dec.FromString(payload) if dec is not None else json.loads(payload)))
            if until(out):
                break
    return out
