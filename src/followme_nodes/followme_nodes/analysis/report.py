"""Text output of ``followme analyze``: the paper's Table 1 layout, per UAV, and run comparisons."""
from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any


def _n(x: Any, fmt: str = "{:.2f}", none: str = "-") -> str:
    return none if x is None else fmt.format(x)


def _row(label: str, s: dict | None, e: dict | None, width: int = 10) -> str:
    s = s or {}
    e = e or {}
    return (f"{label:<{width}}" + "".join(f"{_n(s.get(k)):>9}" for k in ("mean", "max", "std")) + "   "
            + "".join(f"{_n(e.get(k)):>9}" for k in ("mean", "max", "std")))


def table(doc: dict[str, Any], per_uav: bool = True) -> str:
    """A human-readable report of one analysis document (:mod:`.schema`)."""
    w = doc["window"]
    lines = [
        f"bag: {doc['bag']}",
        f"engine: {doc['engine'] or '?'}; {doc['uavs']} UAVs; formation {doc['formation']}, "
        f"d = {_n(doc['distance_m'], '{:g}')} m; "
        f"Coordinates period {_n(doc['period_s'], '{:g}')} s",
        f"Follow-me window {w['start_s']:.1f} - {w['end_s']:.1f} s ({doc['duration_s']:.1f} s, from {w['source']}); "
        f"time base {doc['time_base']}; sigma/epsilon on a {doc['dt_s']:g} s grid ({doc['samples']} samples)",
        "",
        f"{'':10}{'sigma (m)':>27}   {'epsilon (m)':>27}",
        f"{'':10}{'mean':>9}{'max':>9}{'std':>9}   {'mean':>9}{'max':>9}{'std':>9}",
        _row("overall", doc["sigma"], doc["epsilon"]),
        "  (overall = mean / max / std across the slaves of each slave's time-mean error, as the paper's "
        "Tables 1 and 2;",
        f"   over all {doc['samples']} x {doc['uavs'] - 1} samples: sigma {_n(doc['sigma_samples']['mean'])} / "
        f"{_n(doc['sigma_samples']['max'])} / {_n(doc['sigma_samples']['std'])}, epsilon "
        f"{_n(doc['epsilon_samples']['mean'])} / {_n(doc['epsilon_samples']['max'])} / "
        f"{_n(doc['epsilon_samples']['std'])})",
    ]
    if per_uav:
        lines += ["", f"{'uav':>5}{'slot':>5}{'sig mean':>9}{'max':>7}{'std':>6}{'eps mean':>9}{'max':>7}{'std':>6}"
                      f"{'lag s':>7}{'loss %':>8}{'nn min':>8}{'flight s':>9}{'dist m':>9}  state"]
        for u in doc["per_uav"]:
            s, e, ml = u["sigma"] or {}, u["epsilon"] or {}, u["message_loss"]
            loss = None if not ml or ml.get("loss_ratio") is None else 100.0 * ml["loss_ratio"]
            lines.append(
                f"{u['id']:>5}{_n(u['slot'], '{:d}', 'M'):>5}{_n(s.get('mean')):>9}{_n(s.get('max'), '{:.1f}'):>7}"
                f"{_n(s.get('std'), '{:.1f}'):>6}{_n(e.get('mean')):>9}{_n(e.get('max'), '{:.1f}'):>7}"
                f"{_n(e.get('std'), '{:.1f}'):>6}{_n(u['lag_s'], '{:.1f}'):>7}{_n(loss, '{:.1f}'):>8}"
                f"{_n(u['nearest_neighbour_m']['min'], '{:.1f}'):>8}{_n(u['flight_time_s'], '{:.0f}'):>9}"
                f"{_n(u['distance_flown_m'], '{:.0f}'):>9}  {u['final_state'] or '-'}")
    nn, c, ml, lag = doc["nearest_neighbour_m"], doc["collisions"], doc["message_loss"], doc["lag_s"]
    lines += ["",
              f"nearest neighbour (3-D, Follow me): min {_n(nn['min'])} m (uav {_n(nn['uav_at_min'], '{}')} at "
              f"{_n(nn['t_min_s'], '{:.1f}')} s), mean {_n(nn['mean'])} m",
              f"collisions (horizontal < {c['horizontal_m']:g} m and vertical < {c['vertical_m']:g} m, "
              f"airborne): {c['count']}"]
    for ev in c["events"][:10]:
        lines.append(f"  t = {ev['t_s']:.1f} s: uav {ev['a']} - uav {ev['b']} "
                     f"({ev['horizontal_m']:.1f} m horizontal, {ev['vertical_m']:.1f} m vertical)")
    if c["count"] > 10:
        lines.append(f"  ... {c['count'] - 10} more")
    if ml["coordinates_sent"] is None:
        lines.append("Coordinates loss: not recorded (no protocol topics)")
    else:
        lines.append(f"Coordinates sent by the master: {ml['coordinates_sent']}; loss per slave mean "
                     f"{_n(None if ml['mean_loss_ratio'] is None else 100 * ml['mean_loss_ratio'], '{:.1f}')} %, max "
                     f"{_n(None if ml['max_loss_ratio'] is None else 100 * ml['max_loss_ratio'], '{:.1f}')} %")
    lines.append(f"follower lag (shift aligning each slave with its slot, 0-15 s): mean {_n(lag['mean'])} s, "
                 f"min {_n(lag['min'])} s, max {_n(lag['max'])} s")
    ft, dist = doc["flight_time_s"], doc["distance_flown_m"]
    lines.append(f"flight time: master {_n(ft['master'], '{:.1f}')} s, longest {_n(ft['max'], '{:.1f}')} s; "
                 f"distance flown: master {_n(dist['master'], '{:.0f}')} m, all UAVs {_n(dist['total'], '{:.0f}')} m")
    drops = doc.get("drops")
    if drops and drops["recorded"]:
        why = ", ".join(f"{r} {n}" for r, n in drops["by_reason"].items() if n) or "none"
        lines.append(f"protocol frames refused: {drops['total']} ({why})")
    elif drops is not None:
        lines.append("protocol frames refused: not recorded (no counters topics)")
    lines.append(f"analysed in {doc['analysis_time_s']:.2f} s")
    return "\n".join(lines)


COMPARE_HEADER = (f"{'run':<24}{'engine':>7}{'uavs':>5}{'formation':>10}{'d m':>6}{'T s':>6}{'dur s':>7}"
                  f"{'sig mean':>9}{'max':>7}{'std':>6}{'eps mean':>9}{'max':>7}{'std':>6}"
                  f"{'nn min':>8}{'coll':>5}{'loss %':>7}{'lag s':>6}")


def compare_row(doc: dict[str, Any]) -> str:
    s, e = doc["sigma"], doc["epsilon"]
    name = os.path.basename(doc["bag"])
    if len(name) > 23:
        name = name[:20] + "..."
    loss = doc["message_loss"]["mean_loss_ratio"]
    return (f"{name:<24}{(doc['engine'] or '?'):>7}{doc['uavs']:>5}{doc['formation']:>10}"
            f"{_n(doc['distance_m'], '{:g}'):>6}{_n(doc['period_s'], '{:g}'):>6}{_n(doc['duration_s'], '{:.0f}'):>7}"
            f"{_n(s['mean']):>9}{_n(s['max']):>7}{_n(s['std']):>6}{_n(e['mean']):>9}{_n(e['max']):>7}{_n(e['std']):>6}"
            f"{_n(doc['nearest_neighbour_m']['min'], '{:.1f}'):>8}{doc['collisions']['count']:>5}"
            f"{_n(None if loss is None else 100 * loss, '{:.1f}'):>7}{_n(doc['lag_s']['mean'], '{:.1f}'):>6}")


def compare_table(docs: Sequence[dict[str, Any]]) -> str:
    """One row per run (the paper's Table 2 layout, plus safety and link figures)."""
    return "\n".join([COMPARE_HEADER] + [compare_row(d) for d in docs] +
                     ["(sigma/epsilon: mean / max / std across slaves of each slave's time-mean error, m)"])
