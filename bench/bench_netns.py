"""DDS across hosts: discovery time and message latency between network namespaces (one per
host, veth pairs on a bridge, the project's unicast Fast DDS profile) against one host (loopback).

Each run (test/multihost/dds_check.py, in a private ``unshare -n -m``): a ponger starts and is
ready, then a pinger starts; discovery = the pinger's publisher created → matched with the
ponger's subscription; latency = half the round trip of 200 pings (reliable, 50 Hz, rclpy
``spin_once`` loops on both ends).  Median of ``--runs`` runs, every run listed.

Run: ``.venv/bin/python -m bench.bench_netns [--runs 3]`` (root or CAP_SYS_ADMIN); writes
``bench/results/netns.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

from bench._common import Figure, commit, machine, write_results

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "test", "multihost"))


def main(argv=None) -> int:
    from netns import capability, run_isolated

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=8.0, help="ping phase per pair, s")
    a = ap.parse_args(argv)
    why = capability()
    if why:
        print(f"bench_netns: skipped: {why}", file=sys.stderr)
        return 0
    doc = {"benchmark": "netns", "commit": commit(), "machine_before": machine(),
           "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "figures": [], "runs": []}
    loads = []
    for _ in range(a.runs):
        load0 = os.getloadavg()[0]
        r = run_isolated(os.path.join(ROOT, "test", "multihost", "dds_check.py"), str(a.seconds), timeout=300)
        line = next(ln for ln in r.stdout.splitlines() if ln.startswith("RESULT "))
        d = json.loads(line[7:])
        loads.append([round(load0, 2), round(os.getloadavg()[0], 2)])
        run = {"outsider_received": d["c"]}
        for k in ("b", "loopback"):
            rtt = sorted(d[k]["rtt_s"])
            run[k] = {"discovery_s": round(d[k]["discovery_s"], 4), "pings": len(rtt),
                      "one_way_ms_median": round(500 * statistics.median(rtt), 3),
                      "one_way_ms_p95": round(500 * rtt[int(0.95 * len(rtt))], 3)}
        doc["runs"].append(run)
    for k, where in (("b", "across namespaces"), ("loopback", "one host, loopback")):
        for m, name, unit in (("discovery_s", "discovery", "s"), ("one_way_ms_median", "latency (median)", "ms"),
                              ("one_way_ms_p95", "latency (p95)", "ms")):
            vals = [run[k][m] for run in doc["runs"]]
            doc["figures"].append(Figure(name=f"{name}, {where}", unit=unit, median=round(statistics.median(vals), 4),
                                         runs=vals, loads=loads, higher_is_better=False,
                                         command="python -m bench.bench_netns").as_dict())
    doc["machine_after"] = machine()
    for f in doc["figures"]:
        print(f"{f['name']}: median {f['median']} {f['unit']}, runs {f['runs']}", flush=True)
    print(f"wrote {write_results('netns', doc)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
