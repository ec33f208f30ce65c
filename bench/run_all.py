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
import datetime as _dt
import glob
import json
import os
import platform
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RESULTS = os.path.join(HERE, "results")
REPORT = os.path.join(ROOT, "docs", "benchmarks.md")


def machine() -> dict:
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu)
    except OSError:
        pass
    return {"nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(), "platform": platform.platform(),
            "loadavg": [round(x, 2) for x in os.getloadavg()]}


def discover() -> list[str]:
    return sorted(os.path.splitext(os.path.basename(p))[0] for p in glob.glob(os.path.join(HERE, "bench_*.py")))


def docstring(name: str) -> str:
    try:
        with open(os.path.join(HERE, f"{name}.py")) as f:
            return ast.get_docstring(ast.parse(f.read())) or ""
    except (OSError, SyntaxError):
        return ""


def run_benchmarks(names: list[str]) -> dict[str, dict]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONDONTWRITEBYTECODE="1")
    status = {}
    for name in names:
        print(f"== {name}", flush=True)
        m0 = machine()
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", f"bench.{name}"], cwd=ROOT, env=env)
        status[name] = {"returncode": p.returncode, "wall_s": round(time.perf_counter() - t0, 1),
                        "loadavg_before": m0["loadavg"], "loadavg_after": machine()["loadavg"]}
        print(f"== {name}: exit {p.returncode} in {status[name]['wall_s']} s", flush=True)
    return status


# --- report ------------------------------------------------------------------------------------

def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if abs(v) < 1e5 else f"{v:.0f}"
    if isinstance(v, (list, tuple)) and all(not isinstance(x, (dict, list)) for x in v):
        return ", ".join(_fmt(x) for x in v[:8]) + (" …" if len(v) > 8 else "")
    return str(v).replace("|", "\\|")


def _flatten(obj, prefix="") -> list[tuple[str, object]]:
    rows: list[tuple[str, object]] = []
    if isinstance(obj, dict):
        for k, v in obj.items():
            rows += _flatten(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(obj, list) and obj and all(isinstance(x, dict) for x in obj):
        for i, x in enumerate(obj):
            label = next((f"{k}={x[k]}" for k in ("n", "name", "uavs", "size") if k in x), str(i))
            rows += _flatten(x, f"{prefix}[{label}]")
    else:
        rows.append((prefix, obj))
    return rows


def _machine_of(doc: dict) -> str:
    for key in ("machine_before", "machine"):
        m = doc.get(key)
        if isinstance(m, dict):
            return ", ".join(f"{k} {_fmt(v)}" for k, v in m.items())
    bits = [f"{k} {doc[k]}" for k in ("cpus", "nproc", "cpu", "machine", "python") if k in doc and
            not isinstance(doc[k], (dict, list))]
    return ", ".join(bits) + " (as recorded by the benchmark)" if bits else ""


def _batch_section(doc: dict) -> list[str]:
    prev = {(p.get("n"), p.get("record_rate_hz")): p for p in (doc.get("previous") or {}).get("runs", [])}
    out = ["| N | record rate (Hz) | RTF (bag) | RTF (no bag) | goal | met | previous RTF (bag / no bag) | "
           "peak RSS (MB) | bag (MB) | bag write cost (s) | bag write (MB/s) | wall (s) | load before/after |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in doc.get("runs", []):
        wb = r.get("with_bag", {})
        p = prev.get((r["n"], r.get("record_rate_hz")))
        before = f"{_fmt(p.get('rtf'))} / {_fmt(p.get('rtf_no_bag'))}" if p else "-"
        runs_b = wb.get("rtf_engine_all")
        rtf_b = _fmt(r['rtf']) + (f" (runs {', '.join(map(str, runs_b))})" if runs_b else "")
        out.append(f"| {r['n']} | {_fmt(r.get('record_rate_hz') or 10.0)} | {rtf_b} | {_fmt(r['rtf_no_bag'])} | "
                   f"{_fmt(r.get('goal_rtf') or '-')} | "
                   f"{'-' if r.get('goal_met') is None else ('yes' if r['goal_met'] else '**no**')} | {before} | "
                   f"{_fmt(r['peak_rss_mb'])} | {_fmt(r['bag_mb'])} | {_fmt(r['bag_write_cost_s'])} | "
                   f"{_fmt(r.get('bag_write_mb_per_s'))} | {_fmt(wb.get('engine_wall_s'))} | "
                   f"{_fmt(wb.get('loadavg_1min_before_after'))} |")
    if doc.get("previous"):
        pv = doc["previous"]
        out += ["", f"Previous: the run of {pv.get('started')} (commit {pv.get('commit') or 'not recorded'}), kept by "
                    "`bench_batch` as the baseline for this one."]
    cmds = sorted({r.get("with_bag", {}).get("command", "") for r in doc.get("runs", [])} - {""})
    if cmds:
        out += ["", "Per-figure commands (each in a fresh process): " + "; ".join(f"`{c}`" for c in cmds)]
    for p in doc.get("profiles", []):
        out += ["", f"cProfile, N = {p['n']}, {p['duration_s']:g} s of pilot trace ({p['sim_s']:.0f} s simulated, "
                    f"{p['profiled_wall_s']:.1f} s wall under the profiler; `{p['command']}`), top by own time:", "",
                "| function | calls | own time (s) | share |", "|---|---|---|---|"]
        for row in p["top_by_tottime"][:12]:
            out.append(f"| `{row['function']}` | {row['calls']} | {row['tottime_s']} | {row['share_of_total']:.1%} |")
    return out


def build_report(status: dict[str, dict] | None = None) -> str:
    now = machine()
    lines = ["# Benchmarks", "",
             "Generated by `make bench` (`python -m bench.run_all`): it runs every `bench/bench_*.py`, each writing "
             "`bench/results/<name>.json`, then rebuilds this page from all of them.  Rebuild the page only: "
             "`.venv/bin/python -m bench.run_all --report-only`.", "",
             f"Report machine: {now['nproc']} cores, {now['cpu']}, Python {now['python']}, {now['platform']}; "
             f"load average {_fmt(now['loadavg'])} at report time.  The machine is shared with other jobs, so "
             "every figure carries the load it was measured under where the benchmark records it.", ""]
    for path in sorted(glob.glob(os.path.join(RESULTS, "*.json"))):
        name = os.path.splitext(os.path.basename(path))[0]
        try:
            with open(path) as f:
                doc = json.load(f)
        except (OSError, ValueError) as exc:
            lines += [f"## {name}", "", f"(unreadable: {exc})", ""]
            continue
        module = f"bench_{name}"
        mtime = _dt.datetime.fromtimestamp(os.path.getmtime(path)).strftime("%Y-%m-%d %H:%M")
        desc = docstring(module).split("\n\n")[0].replace("\n", " ")
        lines += [f"## {name}", ""]
        if desc:
            lines += [desc, ""]
        lines += [f"- results: `bench/results/{name}.json` (written {mtime})",
                  f"- reproduce: `.venv/bin/python -m bench.{module}`" + ("" if os.path.exists(
                      os.path.join(HERE, f"{module}.py")) else " (module not found: results kept from an earlier run)")]
        mach = _machine_of(doc)
        lines.append(f"- machine: {mach or 'not recorded by the benchmark; see the report machine above'}")
        if status and module in status:
            s = status[module]
            lines.append(f"- this `make bench`: exit {s['returncode']}, {s['wall_s']} s, load "
                         f"{_fmt(s['loadavg_before'])} → {_fmt(s['loadavg_after'])}")
        lines.append("")
        if name == "batch":
            lines += _batch_section(doc)
        else:
            flat = [(k, v) for k, v in _flatten(doc) if not isinstance(v, dict)]
            lines += ["| figure | value |", "|---|---|"]
            lines += [f"| `{k}` | {_fmt(v)} |" for k, v in flat[:80]]
            if len(flat) > 80:
                lines.append(f"| … | {len(flat) - 80} more in the JSON |")
        notes = doc.get("notes")
        if isinstance(notes, list) and notes:
            lines += ["", "Notes:", ""] + [f"- {n}" for n in notes]
        lines.append("")
    if status:
        missing = [m for m in status if not os.path.exists(os.path.join(RESULTS, m.removeprefix("bench_") + ".json"))]
        if missing:
            lines += ["## Benchmarks without results", ""] + [f"- `{m}` (exit {status[m]['returncode']})"
                                                               for m in missing] + [""]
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
    with open(REPORT, "w") as f:
        f.write(build_report(status))
    print(f"wrote {os.path.relpath(REPORT, ROOT)}")
    return 1 if status and any(s["returncode"] for s in status.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
