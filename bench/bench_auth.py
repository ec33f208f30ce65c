"""Cost of authenticating the protocol: per message, and over a whole flight.

Per message (µs, median over ``--rounds`` rounds of ``--n`` messages each, every round listed):
the sender's ``encode`` (plain codec) vs ``Signer.encode`` (tag), the receiver's ``decode`` vs
``Verifier.open`` (tag checked, no cache) and vs ``open`` + ``Admission.check`` (the whole
acceptance), for a Coordinates (the 10 Hz..1 Hz broadcast) and a TakeOff of 8 slaves.

Whole flight: the batch engine, 9 UAVs, 120 s of the trace, wall time from ``run_batch`` called to
return with the bag closed, ``--insecure`` vs an ephemeral key, alternating, 3 runs each.

Run: ``.venv/bin/python -m bench.bench_auth [--rounds 5] [--n 20000] [--flights 3]``; writes
``bench/results/auth.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time

from followme_core.messages import Coordinates, TakeOff
from followme_core.protocol.admission import Admission
from followme_msgs_py.auth import Signer, Verifier, ephemeral_key
from followme_msgs_py.codec import decode, encode

from .run_all import machine

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results", "auth.json")


def _messages(kind: str, n: int) -> list:
    if kind == "coordinates":
        return [Coordinates(sender=0, seq=k + 1, stamp=k * 0.1, position=(1.0 * k, 2.0, 20.0), heading=0.5,
                            velocity=(1.0, 0.0, 0.0)) for k in range(n)]
    return [TakeOff(sender=0, seq=k + 1, stamp=k * 0.1, origin_lat_deg=39.7, origin_lon_deg=-0.7, position=(0, 0, 0),
                    heading=0.0, formation=1, distance=75.0, altitude=20.0, slave_ids=tuple(range(1, 9)))
            for k in range(n)]


def _per_message_us(fn, items) -> float:
    t0 = time.perf_counter()
    for x in items:
        fn(x)
    return (time.perf_counter() - t0) / len(items) * 1e6


def per_message(n: int, rounds: int) -> dict:
    key = ephemeral_key()
    signer = Signer(key, epoch=1)
    out = {}
    for kind in ("coordinates", "takeoff"):
        msgs = _messages(kind, n)
        plain = [encode(m) for m in msgs]
        signed = [signer.encode(m) for m in msgs]
        runs: dict[str, list[float]] = {k: [] for k in ("encode", "sign", "decode", "verify", "verify+admit")}
        for _ in range(rounds):
            runs["encode"].append(_per_message_us(encode, msgs))
            runs["sign"].append(_per_message_us(signer.encode, msgs))
            runs["decode"].append(_per_message_us(decode, plain))
            v = Verifier(key, cache=0)
            runs["verify"].append(_per_message_us(v.open, signed))
            v = Verifier(key, cache=0)
            adm = Admission(max_age_s=1e9)

            def accept(f, v=v, adm=adm):
                o = v.open(f)
                return adm.check(o.msg.sender, o.msg.seq, o.msg.stamp, o.epoch, o.msg.stamp)

            runs["verify+admit"].append(_per_message_us(accept, signed))
        med = {k: round(statistics.median(v), 3) for k, v in runs.items()}
        out[kind] = {"frame_bytes": {"plain": len(plain[0]), "signed": len(signed[0])},
                     "median_us": med, "runs_us": {k: [round(x, 3) for x in v] for k, v in runs.items()},
                     "added_us": {"sender": round(med["sign"] - med["encode"], 3),
                                  "receiver": round(med["verify+admit"] - med["decode"], 3)}}
    return out


def flights(k: int) -> dict:
    from followme_sim.batch import run_batch
    from followme_sim.mission import Mission

    m = Mission(uavs=9, duration_s=120.0)
    runs: dict[str, list[float]] = {"insecure": [], "authenticated": []}
    sigma: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as d:
        run_batch(m, os.path.join(d, "warm.mcap"))  # compile / cache warm-up, not timed
        for _ in range(k):
            for name in runs:
                t0 = time.perf_counter()
                r = run_batch(m, os.path.join(d, f"{name}.mcap"), insecure=name == "insecure")
                runs[name].append(round(time.perf_counter() - t0, 3))
                sigma[name] = round(r.errors.sigma_overall.mean, 4)
    med = {n: statistics.median(v) for n, v in runs.items()}
    return {"mission": "batch engine, 9 UAVs, matrix 75 m, 120 s of the trace", "wall_s_runs": runs,
            "wall_s_median": med, "overhead_ratio": round(med["authenticated"] / med["insecure"], 3),
            "sigma_mean_m": sigma}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--flights", type=int, default=3)
    a = ap.parse_args(argv)
    before = machine()
    doc = {"benchmark": "auth", "machine": before, "per_message": per_message(a.n, a.rounds),
           "flight": flights(a.flights)}
    doc["machine"]["loadavg_after"] = [round(x, 2) for x in os.getloadavg()]
    os.makedirs(os.path.dirname(RESULTS), exist_ok=True)
    with open(RESULTS, "w") as f:
        json.dump(doc, f, indent=1)
    print(json.dumps({k: v["median_us"] for k, v in doc["per_message"].items()}, indent=1))
    print(json.dumps(doc["flight"]["wall_s_median"]), doc["flight"]["overhead_ratio"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
