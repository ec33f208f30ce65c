"""A :class:`~.model.Frame` as Foxglove messages (foxglove-sdk schemas) and JSON series.

Frames: ``map`` (local ENU) and ``uav{id}/base_link`` (:mod:`followme_msgs_py.tf` names), so the
3D panel draws the bag's ``/tf`` and this server's alike.  ENU orientation from the compass
heading: yaw = π/2 − heading.
"""
from __future__ import annotations

import math

import numpy as np
from foxglove import messages as fm

from followme_msgs_py.tf import MAP_FRAME, base_link

from .model import Frame

MASTER_COLOR = (0.15, 0.45, 1.0)
STATE_COLORS = {"following": (0.1, 0.8, 0.2), "hold": (1.0, 0.55, 0.0), "landing": (0.6, 0.6, 0.6),
                "landed": (0.4, 0.4, 0.4)}
OTHER_COLOR = (0.95, 0.85, 0.1)
SLOT_COLOR = (0.9, 0.9, 0.9)
ERROR_COLOR = (1.0, 0.2, 0.6)


def _color(rgb, a: float = 1.0) -> fm.Color:
    return fm.Color(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=a)


def _stamp(t_ns: int) -> fm.Timestamp:
    sec, nsec = divmod(max(int(t_ns), 0), 1_000_000_000)
    return fm.Timestamp(sec, nsec)


def _yaw_quat(heading: float) -> fm.Quaternion:
    yaw = math.pi / 2 - heading
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _pose(p, q: fm.Quaternion | None = None) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                   orientation=q or fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))


def _loss_color(loss: float) -> tuple[float, float, float]:
    """Green (no loss) to red (every Coordinates lost); grey before any was sent."""
    if not math.isfinite(loss):
        return (0.5, 0.5, 0.5)
    x = min(max(loss, 0.0), 1.0) ** 0.5  # a few % already shows
    return (x, 1.0 - x, 0.1)


def transforms(frame: Frame) -> fm.FrameTransforms:
    """``map`` → ``uav{id}/base_link`` of every vehicle."""
    st = _stamp(frame.t_ns)
    return fm.FrameTransforms(transforms=[
        fm.FrameTransform(timestamp=st, parent_frame_id=MAP_FRAME, child_frame_id=base_link(u),
                          translation=fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                          rotation=_yaw_quat(frame.heading[u]))
        for u, p in sorted(frame.pos.items())])


def vehicles(frame: Frame, size_m: float = 3.0) -> fm.SceneUpdate:
    """A body (cube and heading arrow, coloured by protocol state) and a label ``uav{id} state``
    per vehicle, locked to its ``base_link``."""
    st = _stamp(frame.t_ns)
    out = []
    for u in sorted(frame.pos):
        state = frame.states.get(u, "?")
        rgb = MASTER_COLOR if u == frame.master else STATE_COLORS.get(state, OTHER_COLOR)
        role = "master" if u == frame.master else "slave"
        out.append(fm.SceneEntity(
            timestamp=st, frame_id=base_link(u), id=f"uav{u}", frame_locked=True,
            metadata=[fm.KeyValuePair(key="role", value=role), fm.KeyValuePair(key="state", value=state)],
            cubes=[fm.CubePrimitive(pose=_pose((0, 0, 0)), size=fm.Vector3(x=size_m, y=size_m, z=size_m / 3),
                                    color=_color(rgb))],
            arrows=[fm.ArrowPrimitive(pose=_pose((0, 0, 0)), shaft_length=2 * size_m, shaft_diameter=size_m / 6,
                                      head_length=size_m / 2, head_diameter=size_m / 3, color=_color(rgb))],
            texts=[fm.TextPrimitive(pose=_pose((0, 0, size_m)), billboard=True, font_size=14.0,
                                    scale_invariant=True, color=_color((1, 1, 1)), text=f"uav{u} {state}")]))
    return fm.SceneUpdate(entities=out)


def slots(frame: Frame, radius_m: float = 1.5) -> fm.SceneUpdate:
    """The slots the master's last Coordinates implies (spheres in ``map``) and each slave's error
    vector (an arrow from the slave to its slot, with its length in metres)."""
    st = _stamp(frame.t_ns)
    out = []
    for u, s in sorted(frame.slots.items()):
        e = frame.errors[u]
        dist = float(np.linalg.norm(e))
        p = frame.pos[u]
        arrows = []
        if dist > 1e-3:
            yaw = math.atan2(e[1], e[0])
            pitch = -math.atan2(e[2], math.hypot(e[0], e[1]))
            cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), math.sin(pitch / 2)
            q = fm.Quaternion(x=-sy * sp, y=cy * sp, z=sy * cp, w=cy * cp)  # yaw about z, then pitch about y
            head = min(dist / 3, 2.0)
            arrows.append(fm.ArrowPrimitive(pose=_pose(p, q), shaft_length=max(dist - head, 0.0),
                                            shaft_diameter=0.3, head_length=head, head_diameter=0.9,
                                            color=_color(ERROR_COLOR)))
        out.append(fm.SceneEntity(
            timestamp=st, frame_id=MAP_FRAME, id=f"slot{u}",
            spheres=[fm.SpherePrimitive(pose=_pose(s), size=fm.Vector3(x=2 * radius_m, y=2 * radius_m,
                                                                       z=2 * radius_m), color=_color(SLOT_COLOR, 0.5))],
            arrows=arrows,
            texts=[fm.TextPrimitive(pose=_pose((s[0], s[1], s[2] - 2 * radius_m)), billboard=True, font_size=12.0,
                                    scale_invariant=True, color=_color(SLOT_COLOR),
                                    text=f"slot of uav{u}: {dist:.1f} m")]))
    return fm.SceneUpdate(entities=out)


def links(frame: Frame) -> fm.SceneUpdate:
    """A line master → slave per radio link, green to red by its recent Coordinates loss, labelled
    with the loss over the last window and over the flight."""
    st = _stamp(frame.t_ns)
    m = frame.pos.get(frame.master)
    out = []
    for link in frame.links:
        p = frame.pos.get(link.uav)
        if m is None or p is None:
            continue
        rgb = _loss_color(link.loss_recent)
        mid = (np.asarray(m) + np.asarray(p)) / 2
        pct = "-" if not math.isfinite(link.loss_recent) else f"{100 * link.loss_recent:.0f} %"
        out.append(fm.SceneEntity(
            timestamp=st, frame_id=MAP_FRAME, id=f"link{link.uav}",
            lines=[fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineStrip, pose=_pose((0, 0, 0)), thickness=2.0,
                                    scale_invariant=True, points=[fm.Point3(x=float(a[0]), y=float(a[1]), z=float(a[2]))
                                                                  for a in (m, p)], color=_color(rgb, 0.8))],
            texts=[fm.TextPrimitive(pose=_pose(mid), billboard=True, font_size=11.0, scale_invariant=True,
                                    color=_color(rgb), text=f"loss {pct} ({link.sent - link.heard}/{link.sent})")]))
    return fm.SceneUpdate(entities=out)


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def metrics(frame: Frame) -> dict:
    """JSON for the plots: ``t_s``, ``sigma_mean_m``/``sigma_max_m``, ``epsilon_mean_m``/``epsilon_max_m``,
    ``loss_mean`` (recent, 0..1), and per slave ``uav{id}``: sigma_m, epsilon_m, loss_recent, loss_total."""
    sig, eps = list(frame.sigma.values()), list(frame.epsilon.values())
    recent = [lk.loss_recent for lk in frame.links if math.isfinite(lk.loss_recent)]
    out: dict = {"t_s": frame.t_ns / 1e9,
                 "sigma_mean_m": _finite(np.mean(sig)) if sig else None,
                 "sigma_max_m": _finite(np.max(sig)) if sig else None,
                 "epsilon_mean_m": _finite(np.mean(eps)) if eps else None,
                 "epsilon_max_m": _finite(np.max(eps)) if eps else None,
                 "loss_mean": _finite(np.mean(recent)) if recent else None}
    for lk in frame.links:
        out[f"uav{lk.uav}"] = {"sigma_m": _finite(frame.sigma.get(lk.uav, math.nan)),
                               "epsilon_m": _finite(frame.epsilon.get(lk.uav, math.nan)),
                               "loss_recent": _finite(lk.loss_recent), "loss_total": _finite(lk.loss_total),
                               "heard": lk.heard, "sent": lk.sent}
    return out


def states(frame: Frame) -> dict:
    """JSON ``{"uav{id}": state}`` of every vehicle, master first."""
    ids = sorted(set(frame.pos) | set(frame.states), key=lambda u: (u != frame.master, u))
    return {f"uav{u}": frame.states.get(u, "?") for u in ids}
