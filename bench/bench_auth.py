"""Cost of authenticating the protocol: per message, and over a whole flight.

Per message (µs; ``--rounds`` rounds, each timing every operation on ``--n`` messages one after
the other, so a busy spell of the shared machine hits all of them alike): the sender's ``encode``
(plain codec) and ``Signer.encode`` (with the tag), the receiver's ``decode`` and ``Verifier.open``
+ ``Admission.check`` (the whole acceptance; no cache), for a Coordinates and a TakeOff of 8
slaves.  Figures: each operation's median over the rounds, and the added cost as the median of
the per-round differences (every round listed).

Whole flight: ``followme fly --engine batch`` (9 UAVs, 120 s of the trace), timed as a whole
process, authenticated (an ephemeral key) and ``--insecure``, ``--repeat`` runs each: the real-time
factor of each.

Run: ``.venv/bin/python -m bench.bench_auth [--rounds 5] [--n 20000] [--repeat 3]``; writes
``bench/results/auth.json``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

from bench._common import Figure, commit, flight_figure, machine, write_results
from followme_core.messages import Coordinates, TakeOff
from followme_core.protocol.admission import Admission
from followme_msgs_py.auth import Signer, Verifier, ephemeral_key
from followme_msgs_py.codec import decode, encode

FLY = ["fly", "--engine", "batch", "--uavs", "9", "--duration", "120", "--no-progress"]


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
        loads = []
        for _ in range(rounds):
            load0 = os.getloadavg()[0]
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
            loads.append([round(load0, 2), round(os.getloadavg()[0], 2)])
        out[kind] = {"frame_bytes": {"plain": len(plain[0]), "signed": len(signed[0])}, "runs_us": runs,
                     "loads": loads}
    return out


def _fig(name: str, values: list[float], loads: list, detail: dict) -> dict:
    return Figure(name=name, unit="µs", median=round(statistics.median(values), 3), runs=[round(v, 3) for v in values],
                  loads=loads, higher_is_better=False, command="python -m bench.bench_auth", detail=detail).as_dict()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--n", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    doc = {"benchmark": "authentication", "commit": commit(), "machine_before": machine(),
           "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "figures": []}
    pm = per_message(a.n, a.rounds)
    for kind, d in pm.items():
        r = d["runs_us"]
        detail = {"frame_bytes": d["frame_bytes"], "runs_us": {k: [round(x, 3) for x in v] for k, v in r.items()}}
        doc["figures"].append(_fig(f"encode, per {kind} (no tag)", r["encode"], d["loads"], detail))
        doc["figures"].append(_fig(f"sign, per {kind}", r["sign"], d["loads"], detail))
        doc["figures"].append(_fig(f"sign, added per {kind} sent", [s - e for s, e in zip(r["sign"], r["encode"])],
                                   d["loads"], detail))
        doc["figures"].append(_fig(f"decode, per {kind} (no tag)", r["decode"], d["loads"], detail))
        doc["figures"].append(_fig(f"verify + admit, per {kind}", r["verify+admit"], d["loads"], detail))
        doc["figures"].append(_fig(f"verify + admit, added per {kind} received",
                                   [v - e for v, e in zip(r["verify+admit"], r["decode"])], d["loads"], detail))
    for label, extra in (("authenticated", []), ("insecure", ["--insecure"])):
        fig = flight_figure(9, FLY + extra, None, a.repeat)
        fig["name"] = f"RTF, batch engine, N = 9, 120 s, {label}"
        doc["figures"].append(fig)
    doc["machine_after"] = machine()
    for f in doc["figures"]:
        print(f"{f['name']}: median {f['median']} {f['unit']}, runs {f['runs']}", flush=True)
    print(f"wrote {write_results('auth', doc)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())



