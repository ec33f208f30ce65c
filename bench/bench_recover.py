"""The recorder SIGKILLed at random moments, then ``followme bag recover``: what is lost.

Each of ``--kills`` runs (test/security/recorder_kill.py): a recorder node process records a
100 Hz heartbeat that carries its wall send time; a random 0..4 s after its first chunk is on the
disk it is SIGKILLed; the file is recovered with ``followme bag recover``; the loss is the kill time minus the
send time of the last heartbeat in the recovered bag.  Goal: at most 1 s every time (the writer
records a chunk once its first message is 0.5 s old, checked every 0.125 s, and every full chunk).

Run: ``.venv/bin/python -m bench.bench_recover [--kills 20]``; writes ``bench/results/recover.json``.
"""
from __future__ import annotations

import argparse
import os
import random
import sys
import tempfile
import time

from bench._common import ROOT, Figure, commit, machine, write_results
from followme_msgs_py.env import ensure_localhost_discovery

sys.path.insert(0, os.path.join(ROOT, "test", "security"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2026)
    a = ap.parse_args(argv)
    ensure_localhost_discovery()
    from recorder_kill import Heartbeat, kill_and_recover

    doc = {"benchmark": "recover", "commit": commit(), "machine_before": machine(),
           "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "figures": []}
    rng = random.Random(a.seed)
    beat = Heartbeat()
    runs, loads = [], []
    try:
        with tempfile.TemporaryDirectory() as d:
            for k in range(a.kills):
                load0 = os.getloadavg()[0]
                runs.append(kill_and_recover(beat, d, rng, k))
                loads.append([round(load0, 2), round(os.getloadavg()[0], 2)])
                print(runs[-1], flush=True)
    finally:
        beat.close()
    losses = [r.get("loss_s", float("inf")) for r in runs]
    detail = {"runs": runs, "recovered": sum(r["recovered"] for r in runs)}
    doc["figures"].append(Figure(name="data lost at a SIGKILL, worst of the kills", unit="s",
                                 median=max(losses), runs=losses, loads=loads, goal=1.0, higher_is_better=False,
                                 command="python -m bench.bench_recover", detail=detail).as_dict())
    doc["figures"][-1]["note"] = "median = the worst kill (every kill must meet the goal)"
    doc["machine_after"] = machine()
    print(f"worst loss {max(losses):.3f} s over {len(losses)} kills; recovered {detail['recovered']}")
    print(f"wrote {write_results('recover', doc)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
