"""``make bench``: run every ``bench/bench_*.py`` (each writes ``bench/results/<name>.json``), then
assemble ``docs/benchmarks.md`` from every ``bench/results/*.json`` (this run's and earlier ones).

Each benchmark runs in its own process, one after the other (they measure time: never in
parallel), with DDS discovery on loopback.  A benchmark that fails is reported and the others
still run; the exit code is then 1.

    .venv/bin/python -m bench.run_all                  # everything
    .venv/bin/python -m bench.run_all --only batch     # bench_batch.py only (comma list)
    .venv/bin/python -m bench.run_all --report-only    # just rebuild docs/benchmarks.md
"""
from __future__ import annotations

import argparse
import ast
import glob
import json
import os
import subprocess
import sys
import time

from followme_msgs_py.env import ensure_localhost_discovery

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RESULTS = os.path.join(HERE, "results")
REPORT = os.path.join(ROOT, "docs", "benchmarks.md")


def discover() -> list[str]:
    return sorted(os.path.splitext(os.path.basename(p))[0] for p in glob.glob(os.path.join(HERE, "bench_*.py")))


def docstring(name: str) -> str:
    try:
        with open(os.path.join(HERE, f"{name}.py")) as f:
            return ast.get_docstring(ast.parse(f.read())) or ""
    except (OSError, SyntaxError):
        return ""


def run_benchmarks(names: list[str]) -> dict[str, dict]:
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    ensure_localhost_discovery(env)
    status = {}
    for name in names:
        print(f"== {name}", flush=True)
        load0 = [round(x, 2) for x in os.getloadavg()]
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", f"bench.{name}"], cwd=ROOT, env=env)
        status[name] = {"returncode": p.returncode, "wall_s": round(time.perf_counter() - t0, 1),
                        "loadavg_before": load0, "loadavg_after": [round(x, 2) for x in os.getloadavg()]}
        print(f"== {name}: exit {p.returncode} in {status[name]['wall_s']} s", flush=True)
    return status


# --- report ------------------------------------------------------------------------------------

def _num(v: float) -> str:
    return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"


def _value(v: float, unit: str) -> str:
    return f"{_num(v)}{unit}" if unit in ("", "x") else f"{_num(v)} {unit}"


def _load(loads: list[list[float]]) -> str:
    flat = [x for pair in loads for x in pair]
    return f"{min(flat):.1f}–{max(flat):.1f}" if flat else "-"


def _met(fig: dict) -> str:
    if fig.get("goal") is None:
        return "-"
    if fig.get("met") is None:
        return f"not judged ({len(fig['runs'])} run{'s' if len(fig['runs']) != 1 else ''})"
    return "yes" if fig["met"] else "**no**"


def _machine(doc: dict) -> str:
    m = doc.get("machine_before") or doc.get("machine") or {}
    return f"{m.get('nproc', '?')} cores, {m.get('cpu', '?')}, Python {m.get('python', '?')}"


def section(name: str, doc: dict) -> list[str]:
    """One short table for a benchmark's figures: goal, median, met, runs, load (1-min average)."""
    lines = [f"## {name}", "", docstring(f"bench_{name}").split("\n\n")[0].replace("\n", " "), "",
             f"Machine: {_machine(doc)}; measured {doc.get('started', '?').replace('T', ' ')}. "
             f"Reproduce: `.venv/bin/python -m bench.bench_{name}`; every run in `bench/results/{name}.json`.", "",
             "| figure | goal | median | met | runs | load |", "|---|---|---|---|---|---|"]
    for f in doc["figures"]:
        goal = "-" if f.get("goal") is None else \
            ("≥ " if f.get("higher_is_better", True) else "≤ ") + _value(f["goal"], f["unit"])
        lines.append(f"| {f['name']} | {goal} | {_value(f['median'], f['unit'])} | {_met(f)} | "
                     f"{', '.join(_num(r) for r in f['runs'])} | {_load(f['loads'])} |")
    notes = doc.get("notes") or []
    return lines + ([""] + [f"- {n}" for n in notes] if notes else []) + [""]


def build_report() -> str:
    lines = ["# Benchmarks", "",
             "Each timing figure is a whole process timed from outside, from its start to its exit (for a "
             "flight: bag closed and σ/ε computed), as the median of its runs (the vehicle model's step, a "
             "kernel timing, is the median over rounds in one process); a goal is judged on the median of at "
             "least 3 runs.  Load is the machine's 1-minute load average before and after each run (the range over the "
             "runs): on a 2-core machine, a load above 2 means other jobs competed for the cores and the figure "
             "is lower than on an idle machine.  `make bench` reruns everything and rebuilds this page; "
             "`.venv/bin/python -m bench.run_all --report-only` rebuilds the page only.", ""]
    for path in sorted(glob.glob(os.path.join(RESULTS, "*.json"))):
        name = os.path.splitext(os.path.basename(path))[0]
        with open(path) as f:
            doc = json.load(f)
        if doc.get("figures"):
            lines += section(name, doc)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Run every bench/bench_*.py, then write docs/benchmarks.md")
    ap.add_argument("--only", help="comma list of benchmarks (batch or bench_batch, ...)")
    ap.add_argument("--report-only", action="store_true", help="do not run anything; rebuild the report")
    ap.add_argument("--list", action="store_true", help="list the benchmarks found")
    a = ap.parse_args(argv)
    names = discover()
    if a.list:
        print("\n".join(names))
        return 0
    if a.only:
        want = {w if w.startswith("bench_") else f"bench_{w}" for w in a.only.split(",") if w}
        unknown = want - set(names)
        if unknown:
            print(f"bench.run_all: no such benchmark {', '.join(sorted(unknown))} (found {', '.join(names)})",
                  file=sys.stderr)
            return 2
        names = [n for n in names if n in want]
    status = None if a.report_only else run_benchmarks(names)
    os.makedirs(os.path.dirname(REPORT), exist_ok=True)
    report = build_report()  # before opening the page: a failing build leaves the old page whole
    with open(REPORT, "w") as f:
        f.write(report)
    print(f"wrote {os.path.relpath(REPORT, ROOT)}")
    return 1 if status and any(s["returncode"] for s in status.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
