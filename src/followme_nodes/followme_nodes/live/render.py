"""A still of the live view drawn with matplotlib from the same :class:`~.model.Frame` the
server sends (top view of ``map``: vehicles with ids and states, slots, error vectors, links
coloured by loss; ε and σ up to that time).  For documents and machines without Foxglove.

``python -m followme_nodes.live.render BAG OUT.png --at SECONDS``
"""
from __future__ import annotations

import argparse
import math

import numpy as np

from followme_msgs_py.bag import BagReader

from . import scene
from .bag_view import TOPICS, _mission_layout
from .model import Frame, SwarmView


def frames_of(path: str, at_s: float, period_s: float = 0.5) -> tuple[Frame, list[dict]]:
    """The frame ``at_s`` seconds after the bag's first message, and the metrics every ``period_s`` before."""
    with BagReader(path) as reader:
        master, offsets = _mission_layout(reader)
        view = SwarmView(master=master, offsets=offsets)
        t_end = reader.start_ns + int(at_s * 1e9)
        due, step, series = reader.start_ns, int(period_s * 1e9), []
        for topic, t_ns, data in reader.raw_messages(TOPICS):
            if t_ns > t_end:
                break
            while t_ns >= due:
                if view.pos:
                    series.append(scene.metrics(view.frame()))
                due += step
            view.feed(topic, t_ns, data)
        return view.frame(), series


def render(frame: Frame, series: list[dict], out: str, title: str = "") -> None:
    """Write the still to ``out`` (PNG)."""
    # lazy: matplotlib (and its Agg backend) only when a frame is rendered
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(13, 7), facecolor="#15151f")
    ax = fig.add_axes([0.03, 0.06, 0.58, 0.88], facecolor="#1e1e2b")
    m = frame.pos.get(frame.master)
    for link in frame.links:
        p = frame.pos.get(link.uav)
        if m is None or p is None:
            continue
        rgb = scene._loss_color(link.loss_recent)
        ax.plot([m[0], p[0]], [m[1], p[1]], color=rgb, lw=1.2, alpha=0.8, zorder=1)
        pct = "-" if not math.isfinite(link.loss_recent) else f"{100 * link.loss_recent:.0f} %"
        ax.text((m[0] + p[0]) / 2, (m[1] + p[1]) / 2, f"loss {pct}", color=rgb, fontsize=7, ha="center")
    for u, s in frame.slots.items():
        ax.add_patch(plt.Circle((s[0], s[1]), 4.0, color=scene.SLOT_COLOR, alpha=0.35, zorder=2))
        p, e = frame.pos[u], frame.errors[u]
        if np.hypot(e[0], e[1]) > 0.5:
            ax.annotate("", xy=(s[0], s[1]), xytext=(p[0], p[1]), zorder=3,
                        arrowprops={"arrowstyle": "->", "color": scene.ERROR_COLOR, "lw": 1.5})
    for u, p in sorted(frame.pos.items()):
        state = frame.states.get(u, "?")
        rgb = scene.MASTER_COLOR if u == frame.master else scene.STATE_COLORS.get(state, scene.OTHER_COLOR)
        h = frame.heading[u]
        ax.plot(p[0], p[1], "s", color=rgb, ms=8, zorder=4)
        ax.plot([p[0], p[0] + 12 * math.sin(h)], [p[1], p[1] + 12 * math.cos(h)], color=rgb, lw=2, zorder=4)
        ax.text(p[0] + 5, p[1] + 5, f"uav{u} {state}", color="white", fontsize=8, zorder=5)
    ax.set_aspect("equal")
    ax.tick_params(colors="#aaaaaa")
    ax.set_xlabel("east (m, map)", color="#aaaaaa")
    ax.set_ylabel("north (m, map)", color="#aaaaaa")
    ax.set_title(title or f"t = {frame.t_ns / 1e9:.1f} s", color="white")
    ax.grid(color="#33334a")
    pad = 40.0
    xs = [p[0] for p in frame.pos.values()] + [s[0] for s in frame.slots.values()]
    ys = [p[1] for p in frame.pos.values()] + [s[1] for s in frame.slots.values()]
    ax.set_xlim(min(xs) - pad, max(xs) + pad)
    ax.set_ylim(min(ys) - pad, max(ys) + pad)
    t = [d["t_s"] - series[0]["t_s"] for d in series] if series else []
    panels = [((("epsilon_mean_m", "ε mean"), ("sigma_mean_m", "σ mean")), "m"),
              ((("loss_mean", "Coordinates loss, last 10 s"),), "0..1")]
    for k, (keys, label) in enumerate(panels):
        axp = fig.add_axes([0.68, 0.56 - 0.48 * k, 0.3, 0.38], facecolor="#1e1e2b")
        for key, name in keys:
            axp.plot(t, [np.nan if d[key] is None else d[key] for d in series], label=name)
        axp.set_ylabel(label, color="#aaaaaa")
        axp.tick_params(colors="#aaaaaa")
        axp.grid(color="#33334a")
        axp.legend(fontsize=8, facecolor="#1e1e2b", labelcolor="white")
    fig.savefig(out, dpi=90, facecolor=fig.get_facecolor())
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m followme_nodes.live.render", description=__doc__.splitlines()[0])
    p.add_argument("bag")
    p.add_argument("out")
    p.add_argument("--at", type=float, default=60.0, help="seconds after the bag's first message")
    a = p.parse_args(argv)
    frame, series = frames_of(a.bag, a.at)
    render(frame, series, a.out, title=f"{a.bag}: t = {a.at:.0f} s (matplotlib still of the live view)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
