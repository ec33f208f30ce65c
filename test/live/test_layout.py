"""The committed Foxglove layout is the generated one, and shows only what the server serves."""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from followme_nodes.live import layout, scene
from followme_nodes.live.model import Frame, Link
from followme_nodes.live.server import LiveServer

LAYOUT = Path(__file__).resolve().parents[2] / "config" / "foxglove" / "followme-layout.json"


def test_committed_layout_is_the_generated_one():
    assert LAYOUT.read_text() == layout.layout_text(), "regenerate: python -m followme_nodes.live.layout " + str(LAYOUT)


def test_layout_topics_and_fields_are_served():
    text = LAYOUT.read_text()
    data = json.loads(text)
    assert data["content"]["type"] == "split"
    with LiveServer(port=0) as server:
        served = {ch.topic() for ch in (server.tf, server.vehicles, server.slots, server.links, server.metrics,
                                        server.states)}
    used = set(re.findall(r'"(/followme/[a-z_/]+)', text))
    assert used and {u.split(".")[0] for u in used} <= served
    frame = Frame(t_ns=1, master=0, pos={0: np.zeros(3), 1: np.ones(3)}, heading={0: 0.0, 1: 0.0},
                  states={0: "follow_me", 1: "following"}, sigma={1: 0.5}, epsilon={1: 2.0},
                  links=[Link(1, 0.1, 0.05, 19, 20)])
    fields = set(scene.metrics(frame))
    plotted = set(re.findall(r'"/followme/metrics\.([a-z_]+)"', text))
    assert plotted and plotted <= fields
