"""The Foxglove layout of the live view (``config/foxglove/followme-layout.json``), built with
foxglove-sdk's layout types: the swarm in 3D (``map`` fixed; vehicles, slots and error vectors,
radio links), ε and σ, the link loss, and the protocol states.

Regenerate the committed file: ``python -m followme_nodes.live.layout config/foxglove/followme-layout.json``.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import foxglove.layouts as fl

from followme_msgs_py.tf import MAP_FRAME

SCENE_TOPICS = ("/followme/vehicles", "/followme/slots", "/followme/links")
METRICS = "/followme/metrics"
STATES = "/followme/states"


def _series(field: str, label: str, color: str) -> fl.PlotSeries:
    return fl.PlotSeries(value=f"{METRICS}.{field}", label=label, color=color, enabled=True,
                         timestamp_method="receiveTime")


def build_layout() -> fl.Layout:
    """The live view's layout: 3D on the left, the time series and states on the right."""
    scene = fl.ThreeDeePanel(title="FollowMe swarm (map, ENU)", config=fl.ThreeDeeConfig(
        follow_tf=MAP_FRAME, follow_mode="follow-none",
        camera_state=fl.ThreeDeeCameraState(distance=350.0, perspective=True, phi=55.0, theta_offset=20.0,
                                            target=(0.0, 0.0, 0.0), target_offset=(0.0, 0.0, 0.0),
                                            target_orientation=(0.0, 0.0, 0.0, 1.0), fovy=45.0, near=0.5,
                                            far=10000.0),
        topics={t: fl.BaseRendererSceneUpdateTopicSettings(visible=True) for t in SCENE_TOPICS}))
    errors = fl.PlotPanel(title="formation error (m)", config=fl.PlotConfig(
        paths=[_series("epsilon_mean_m", "ε mean", "#f5774d"), _series("epsilon_max_m", "ε max", "#b8442a"),
               _series("sigma_mean_m", "σ mean", "#4e98e2"), _series("sigma_max_m", "σ max", "#1c5ea8")],
        show_legend=True, legend_display="floating", show_plot_values_in_legend=True, x_axis_val="timestamp",
        y_axis_label="m"))
    loss = fl.PlotPanel(title="Coordinates loss, last 10 s (0..1)", config=fl.PlotConfig(
        paths=[_series("loss_mean", "mean over the links", "#d94c8c")], show_legend=True, x_axis_val="timestamp",
        min_y_value=0.0))
    states = fl.RawMessagesPanel(title="protocol states", config=fl.RawMessagesConfig(topic_path=STATES,
                                                                                       expansion="all"))
    right = fl.SplitContainer(direction="column", items=[
        fl.SplitItem(proportion=2, content=errors), fl.SplitItem(proportion=1, content=loss),
        fl.SplitItem(proportion=1, content=states)])
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=scene), fl.SplitItem(proportion=2, content=right)]))


def layout_text() -> str:
    """The layout as the committed file holds it (indented JSON)."""
    return json.dumps(json.loads(build_layout().to_json()), indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":
    Path(sys.argv[1]).write_text(layout_text())
