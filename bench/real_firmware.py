"""The real firmware against the model, on the same missions: σ̄, ε̄ and ε max of a FollowMe flight
on ArduCopter SITL (4.7 and 3.5.7) beside the batch and ROS engines flying the same Mission.

Each SITL flight runs in its own loopback-only network namespace (``test/sitl/netns_flight.py``):
the trace's sticks fly the master's real LOITER, the bridges carry the slaves' setpoints to real
GUIDED, the launcher sets the parameters the model assumes (LOIT_SPEED 500 on the master, the
profile's WPNAV speeds and acceleration on the slaves) and reads them back.  How fast SITL really
ran (autopilot seconds per wall second, from every vehicle's time_boot_ms) is kept with each run:
a run whose SITL fell more than 10 % behind the clock it was paced on is marked unfaithful.

Run: ``.venv/bin/python -m bench.real_firmware --runs paper:1,predictive:1,formation+governor:1:turns
[--uavs 9] [--duration 180] [--speedup 1] [--firmware 4.7] [--engines batch,ros] [--keep DIR]``: each run
is ``law[+governor]:period[:pilot]`` (``followme fly --controller law [--governor] --period T
--pilot pilot``; pilot ``sticks`` unless given).  Adds to ``bench/results/real_firmware.json`` (one
entry per firmware, law, governor, pilot, period, swarm, trace window and /clock tick: a new SITL
flight is the entry's ``sitl``, the earlier ones are kept in ``sitl_earlier``).  ``--keep DIR``
keeps each flight's bags and SITL result in DIR/<run>/.
SITL and the flight process run in real time, at niceness ``--nice`` (default -5, where
allowed) so that other jobs on the machine cannot starve them; each run records its niceness
and whether the flight process kept up with every autopilot (odometry gaps).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import shutil
import sys
import tempfile
import time

import numpy as np

from bench._common import RESULTS, ROOT, commit, machine
from followme_sim.mission import Mission
from followme_sim.pilot.trace import default_trace_path

sys.path.insert(0, os.path.join(ROOT, "test", "sitl"))
from netns_flight import CLOCK_PERIOD_S, run_in_netns  # noqa: E402
from sitl_missions import TEST_SITE, firmware, spec  # noqa: E402

OUT = os.path.join(RESULTS, "real_firmware.json")
PROFILE = {"4.7": "arducopter-4.7", "3.5": "arducopter-3.5"}


SETTLE_S = 5.0          # the instantaneous ε max is also given from this long after Follow me starts
ODOM_GAP_S = 0.3        # an odometry gap longer than this (10 Hz streams) means the flight process starved


def figures(summary: dict, bag: pathlib.Path | None = None) -> dict:
    """The paper's table layout (σ̄, ε̄: mean over slaves of each one's time-mean; ε max: the largest
    slave's time-mean), and from the bag the largest instantaneous σ and ε of any slave over the
    Follow-me window (``epsilon_series_max_m``: from the start of Follow me;
    ``epsilon_series_max_settled_m``: from ``SETTLE_S`` later) and when it happened."""
    s, e = summary.get("sigma") or {}, summary.get("epsilon") or {}
    out = {"sigma_mean_m": s.get("mean"), "epsilon_mean_m": e.get("mean"), "epsilon_max_m": e.get("max"),
           "follow_window_s": summary.get("follow_window_s"), "ok": summary.get("ok"),
           "collisions": summary.get("collisions")}
    if bag is not None and bag.exists():
        from followme_nodes.launch_common import errors_from_bag

        try:
            errs, (t0, _t1) = errors_from_bag(bag)
        except ValueError:
            return out
        worst = errs.epsilon.max(axis=1)
        k = int(worst.argmax())
        settled = errs.t >= t0 + SETTLE_S
        out.update(sigma_series_max_m=errs.series_sigma.max, epsilon_series_max_m=errs.series_epsilon.max,
                   epsilon_series_max_after_s=round(float(errs.t[k] - t0), 1),
                   epsilon_series_max_settled_m=float(worst[settled].max()) if settled.any() else None)
    return out


def over_span(bag: pathlib.Path, span_s: float) -> dict | None:
    """σ̄ and ε̄ (paper layout, m) of a flight over only the first ``span_s`` seconds of its
    Follow-me window: a simulated flight reaches Follow me sooner after the mission starts than a
    SITL one does, so over a trace cut at the same mission time it flies seconds more of the
    pilot's trace (cruise, at the end); compared over the same span, both have flown the same
    sticks.  None if the bag cannot say."""
    from followme_nodes.launch_common import errors_from_bag

    try:
        errs, (t0, t1) = errors_from_bag(bag, span_s)
    except (OSError, ValueError):
        return None
    return {"span_s": round(t1 - t0, 1), "sigma_mean_m": errs.sigma_overall.mean,
            "epsilon_mean_m": errs.epsilon_overall.mean}


def span_of(run: dict) -> float | None:
    """A run's Follow-me span (s), from its window (a SITL run's, or an engine's figures)."""
    w = run.get("follow_window_s")
    return float(w[1] - w[0]) if w else None


def delivery(bag: pathlib.Path, window: tuple[float, float] | None = None) -> dict:
    """How well the flight process kept up, from the bag: over the Follow-me ``window`` (s; the
    whole bag if None), every vehicle's largest gap between odometry samples (autopilot stamps, s)
    and how many exceed ``ODOM_GAP_S``."""
    from followme_msgs_py.bag import BagReader

    with BagReader(bag) as r:
        odo = r.odometry_arrays(r"/uav[0-9]+/odom")
    gaps = {}
    for topic, o in odo.items():
        t = o.stamp_ns * 1e-9
        if window is not None:
            t = t[(t >= window[0]) & (t <= window[1])]
        if len(t) > 1:
            gaps[topic] = np.diff(t)
    return {"odom_gap_max_s": round(float(max(g.max() for g in gaps.values())), 2) if gaps else None,
            "odom_gaps_over_limit": int(sum(int((g > ODOM_GAP_S).sum()) for g in gaps.values()))}


def information_delay(bag: pathlib.Path) -> float | None:
    """How old the master's news is when a slave acts on it, s: the mean over the slaves' first
    setpoints after each Coordinates they receive in the Follow-me window (from ``SETTLE_S`` after
    its start) of the setpoint's time less that Coordinates' stamp (the master's odometry sample
    time).  (Later setpoints from the same Coordinates, which laws that resend between messages
    make, are left out: their age is the resend schedule's.)  On SITL this holds the odometry's
    age when the master sends and the flight's executors (a slave acts on a Coordinates one
    ``/clock`` tick after it arrives); the batch engine reads the master's state when it sends
    and acts at once.  None if the bag cannot say."""
    from followme_core.messages import Coordinates
    from followme_msgs_py.bag import BagReader
    from followme_msgs_py.codec import decode
    from followme_nodes.launch_common import follow_window

    try:
        with BagReader(bag) as r:
            _to, t0, t1 = follow_window(r)
            topics = [t for t in r.topics if (t.endswith("/protocol_rx") and t != "/uav0/protocol_rx")
                      or t.endswith("/setpoint")]
            heard: dict[str, float] = {}   # vehicle -> stamp of a Coordinates it has not acted on yet
            ages = []
            for topic, t_ns, msg in r.messages(topics):
                uav = topic.split("/")[1]
                if topic.endswith("/protocol_rx"):
                    try:
                        c = decode(bytes(msg.data))
                    except ValueError:
                        continue
                    if isinstance(c, Coordinates):
                        heard[uav] = c.stamp
                elif uav in heard:
                    stamp = heard.pop(uav)
                    if t0 is not None and t0 + SETTLE_S < t_ns * 1e-9 < (t1 or np.inf):
                        ages.append(t_ns * 1e-9 - stamp)
    except (OSError, ValueError):
        return None
    return round(float(np.mean(ages)), 4) if ages else None


def at_delay(m: Mission, extra_s: float, tmp: pathlib.Path, span_s: float | None) -> dict | None:
    """The batch flight of ``m`` with ``extra_s`` seconds added to its radio's latency (so that its
    slaves act on news as old as a SITL flight's did), σ̄ and ε̄ over ``span_s`` of Follow me."""
    from followme_sim.batch import run_batch

    bag = tmp / f"batch-delay-{extra_s:.3f}.mcap"
    if not bag.exists():
        run_batch(dataclasses.replace(m, extra_latency_s=extra_s), bag, progress=False)
    out = over_span(bag, span_s) if span_s else None
    return None if out is None else {**out, "extra_latency_s": round(extra_s, 3)}


def flight_events(log: pathlib.Path) -> list[str]:
    """The flight log's lines that explain an early end: the master's vehicle coming down, failsafes,
    lost links."""
    keys = ("master vehicle down", "ailsafe", " lost", "crash", "Crash")
    if not log.exists():
        return []
    lines = log.read_text(errors="replace").splitlines()
    return [ln.split("]: ", 1)[-1][:200] for ln in lines if any(k in ln for k in keys)][:20]


def the_mission(version: str, law: str, period: float, uavs: int, duration: float | None,
                governor: bool = False, pilot: str = "sticks") -> Mission:
    return Mission(uavs=uavs, formation="matrix", distance_m=75.0, period_s=period, controller=law,
                   governor=governor, pilot=pilot, firmware=PROFILE[version], duration_s=duration,
                   trace=str(default_trace_path()), start_layout="grid")


def parse_run(item: str) -> tuple[str, bool, float, str]:
    """``law[+governor]:period[:pilot]`` → (law, governor, period s, pilot)."""
    parts = item.split(":")
    if len(parts) not in (2, 3):
        raise ValueError(f"run {item!r} is not law[+governor]:period[:pilot]")
    law, _, gov = parts[0].partition("+")
    if gov not in ("", "governor"):
        raise ValueError(f"run {item!r}: only '+governor' may follow the law")
    return law, gov == "governor", float(parts[1]), parts[2] if len(parts) == 3 else "sticks"


def sim_engines(m: Mission, tmp: pathlib.Path, engines: tuple[str, ...] = ("batch", "ros")) -> dict:
    from followme_nodes.launch import run_ros
    from followme_sim.batch import run_batch

    out: dict = {}
    if "batch" in engines:
        out["batch"] = figures(run_batch(m, tmp / "batch.mcap", progress=False).summary(), tmp / "batch.mcap")
        out["batch"]["information_delay_s"] = information_delay(tmp / "batch.mcap")
    if "ros" in engines:
        out["ros"] = figures(run_ros(m, tmp / "ros.mcap", progress=False).summary(), tmp / "ros.mcap")
    return out


def sitl_flight(m: Mission, version: str, speedup: float, tmp: pathlib.Path, nice: int = 0,
                clock_period_s: float = CLOCK_PERIOD_S) -> dict:
    sp = spec(tmp, m, TEST_SITE, version=version, speedup=speedup,
              wall_timeout_s=2.0 * ((m.duration_s or 700.0) / speedup) + 900.0, nice=nice,
              clock_period_s=clock_period_s)
    load0 = os.getloadavg()[0]
    w0 = time.monotonic()
    r = run_in_netns(sp, tmp / "result.json", sp["wall_timeout_s"] + 300.0)
    speeds = [v for v in (r.get("autopilot_speed") or {}).values() if v is not None]
    out = figures(r.get("summary") or {}, tmp / "flight.mcap")
    out.update(error=r.get("error"), notes=r.get("notes"), wall_s=round(time.monotonic() - w0, 1),
               load_before=round(load0, 2), load_after=round(os.getloadavg()[0], 2), speedup=speedup,
               autopilot_speed_min=round(min(speeds), 3) if speeds else None,
               clock_period_s=sp.get("clock_period_s", CLOCK_PERIOD_S),
               events=flight_events(tmp / "result.log"), niceness=r.get("niceness"))
    if (tmp / "flight.mcap").exists():
        out.update(delivery(tmp / "flight.mcap", out.get("follow_window_s")))
        out["information_delay_s"] = information_delay(tmp / "flight.mcap")
    # faithful: SITL kept its clock's pace and the flight process kept up with every autopilot
    out["faithful"] = bool(speeds) and min(speeds) >= 0.9 * speedup and out.get("odom_gaps_over_limit", 1) == 0
    planned_end = m.duration_s
    window = out.get("follow_window_s")
    out["cut_short"] = bool(window and planned_end and window[1] < planned_end - 2.0)
    return out


def _f(x: float | None) -> str:
    return "–" if x is None else f"{x:.2f}"


def _emax(d: dict) -> str:
    """The largest instantaneous ε, and in brackets the same once settled."""
    if d.get("epsilon_series_max_m") is None:
        return "–"
    settled = d.get("epsilon_series_max_settled_m")
    return _f(d["epsilon_series_max_m"]) + (f" ({settled:.2f})" if settled is not None else "")


def table(doc: dict) -> str:
    """The comparison as a Markdown table, one row per SITL run (newest first): σ̄, ε̄ (paper layout)
    and the largest instantaneous ε (from the start of Follow me; in brackets from ``SETTLE_S`` later)
    in m, for SITL and the batch engine (its σ̄ and ε̄ over the SITL flight's Follow-me span where
    known, see :func:`over_span`); how SITL ran (its speed, the load before, the /clock tick,
    niceness), whether the flight process kept up (odometry gaps over ``ODOM_GAP_S`` in the
    Follow-me window, the largest) and the commit it flew (– before flights recorded it)."""
    rows = ["| firmware | law | pilot | T (s) | UAVs, trace | SITL σ̄ / ε̄ | SITL ε max inst. | batch σ̄ / ε̄ "
            "| batch ε max inst. | batch ε̄ vs SITL | batch ε̄ at SITL's delay (delay) | SITL speed (load), tick, nice "
            "| odometry gaps (largest) | code flown |",
            "|" + " --- |" * 14]
    for e in sorted(doc["entries"], key=lambda e: (e["firmware"], e["law"], e.get("governor", False),
                                                   e.get("pilot", "sticks"), e["period_s"])):
        for st in [e.get("sitl") or {}] + list(reversed(e.get("sitl_earlier", []))):  # newest first
            b = dict(e["sim"].get("batch") or {})
            b.update(st.get("batch_same_span") or {})
            rows.append(_row(e, st, b))
    return "\n".join(rows)


def _ended_early(st: dict, b: dict, margin_s: float = 30.0) -> bool:
    """Did a SITL run's Follow me end more than ``margin_s`` before the batch flight's, on a mission
    that flies the whole trace (the master's vehicle down early: a crash, a failsafe)?"""
    sitl, batch = span_of(st), span_of(b)
    return sitl is not None and batch is not None and sitl < batch - margin_s


def _row(e: dict, st: dict, b: dict) -> str:
    """One SITL run ``st`` of entry ``e`` beside the batch engine's figures ``b``, as a table row."""
    gap = (f"{100.0 * (b['epsilon_mean_m'] / st['epsilon_mean_m'] - 1.0):+.0f} %"
           if st.get("epsilon_mean_m") and b.get("epsilon_mean_m") is not None else "–")
    speed = "–"
    if st.get("autopilot_speed_min"):
        speed = (f"{st['autopilot_speed_min']:.2f}x ({st['load_before']:.0f})"
                 + (f", {st['clock_period_s']:g} s" if st.get("clock_period_s") else "")
                 + (f", {st['niceness']}" if st.get("niceness") is not None else "")
                 + (", cut short" if st.get("cut_short") or _ended_early(st, b) else ""))
    gaps = (f"{st['odom_gaps_over_limit']} ({st['odom_gap_max_s']:.1f} s)"
            if st.get("odom_gaps_over_limit") is not None else "not kept")
    trace = f"{e['uavs']}, {e['trace_s']:g} s" if e.get("trace_s") else f"{e['uavs']}, whole"
    d = st.get("batch_same_delay") or {}
    delayed = (f"{d['epsilon_mean_m']:.2f} ({100.0 * (d['epsilon_mean_m'] / st['epsilon_mean_m'] - 1.0):+.0f} %, "
               f"{st['information_delay_s']:.2f} s)" if d.get("epsilon_mean_m") is not None and st.get("epsilon_mean_m")
               else "–")
    law = e["law"] + ("+governor" if e.get("governor") else "")
    cells = [e["firmware"], law, e.get("pilot", "sticks"), f"{e['period_s']:g}", trace,
             " / ".join(_f(st.get(k)) for k in ("sigma_mean_m", "epsilon_mean_m")), _emax(st),
             " / ".join(_f(b.get(k)) for k in ("sigma_mean_m", "epsilon_mean_m")), _emax(b), gap, delayed, speed, gaps,
             st.get("commit") or "–"]
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="paper:1",
                    help="law[+governor]:period[:pilot],... e.g. paper:1,formation+governor:1:turns")
    ap.add_argument("--engines", default="batch,ros", help="simulated engines flown beside SITL (batch, ros)")
    ap.add_argument("--nice", type=int, default=-5,
                    help="niceness added to SITL and the flight (both run in real time; negative needs root)")
    ap.add_argument("--clock-period", type=float, default=CLOCK_PERIOD_S, help="the flight's /clock tick, s")
    ap.add_argument("--keep", default=None, help="keep each run's bags and SITL result in this folder")
    ap.add_argument("--firmware", default="4.7", choices=("4.7", "3.5"))
    ap.add_argument("--uavs", type=int, default=9)
    ap.add_argument("--duration", type=float, default=180.0, help="seconds of the trace (0: all of it)")
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--no-sitl", action="store_true", help="the sim engines only")
    ap.add_argument("--table", action="store_true", help="print the results as a Markdown table and exit")
    a = ap.parse_args(argv)
    if a.table:
        print(table(json.load(open(OUT))))
        return 0
    if not a.no_sitl and firmware(a.firmware) is None:
        print(f"no SITL binary for {a.firmware} (FOLLOWME_SITL / FOLLOWME_SITL_35 and _PARM)", file=sys.stderr)
        return 2
    doc = json.load(open(OUT)) if os.path.exists(OUT) else {"benchmark": "real_firmware", "entries": []}
    engines = tuple(x for x in a.engines.split(",") if x)
    for item in a.runs.split(","):
        try:
            law, governor, period, pilot = parse_run(item)
            m = the_mission(a.firmware, law, period, a.uavs, a.duration or None, governor, pilot)
        except ValueError as exc:
            print(f"bad run: {exc}", file=sys.stderr)
            return 2
        key = {"firmware": a.firmware, "law": law, "governor": governor, "pilot": pilot, "period_s": period,
               "uavs": a.uavs, "formation": "matrix 75 m", "trace_s": a.duration or None,
               "clock_period_s": a.clock_period}
        # entries measured before these keys existed (their flights ticked /clock every 0.1 s)
        defaults = {"governor": False, "pilot": "sticks", "clock_period_s": 0.1}
        with tempfile.TemporaryDirectory(prefix="realfw-") as tmp:
            t = pathlib.Path(tmp)
            entry = dict(key, sim=sim_engines(m, t, engines), commit=commit(), machine=machine())
            if not a.no_sitl:
                entry["sitl"] = {**sitl_flight(m, a.firmware, a.speedup, t, a.nice, a.clock_period),
                                 "commit": commit()}   # the code this flight flew
            if a.keep:
                dest = pathlib.Path(a.keep) / f"{a.firmware}-{item.replace(':', '_')}-{a.duration or 'whole'}"
                shutil.copytree(t, dest, dirs_exist_ok=True, ignore=shutil.ignore_patterns("eeprom.bin", "*.tlog"))
            if os.path.exists(OUT):   # what other runs wrote meanwhile (a SITL flight takes minutes)
                doc = json.load(open(OUT))
            old = [e for e in doc["entries"] if all(e.get(k, defaults.get(k)) == v for k, v in key.items())]
            if old:   # an engine not flown this time keeps its previous figures
                entry["sim"] = {**old[0].get("sim", {}), **entry["sim"]}
                entry["sitl_earlier"] = old[0].get("sitl_earlier", [])
            if a.no_sitl and old and "sitl" in old[0]:
                entry["sitl"] = old[0]["sitl"]
            elif old and "sitl" in old[0]:   # every SITL run is kept: the newest first, the others after
                entry["sitl_earlier"] = entry["sitl_earlier"] + [old[0]["sitl"]]
            if "batch" in engines:   # the batch flight of this code over each SITL run's own span
                own = entry["sim"]["batch"].get("information_delay_s") or 0.0
                for run in [entry.get("sitl") or {}] + entry.get("sitl_earlier", []):
                    span = span_of(run)
                    if span:
                        run["batch_same_span"] = over_span(t / "batch.mcap", span)
                    if span and run.get("information_delay_s") is not None:  # and at its delay
                        run["batch_same_delay"] = at_delay(m, max(run["information_delay_s"] - own, 0.0), t, span)
        doc["entries"] = [e for e in doc["entries"] if e not in old] + [entry]
        print(json.dumps({k: entry[k] for k in ("law", "governor", "pilot", "period_s")}),
              json.dumps(entry.get("sitl", {}).get("epsilon_mean_m")),
              json.dumps((entry["sim"].get("batch") or {}).get("epsilon_mean_m")),
              json.dumps(((entry.get("sitl") or {}).get("batch_same_span") or {}).get("epsilon_mean_m")), flush=True)
        with open(OUT, "w") as f:
            json.dump(doc, f, indent=1)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
