"""What every benchmark shares: the machine it ran on, its load, and whole-process timing.

A figure is measured as a whole process, from outside: the wall time from starting the command
to its exit (for a flight: with the bag closed and σ/ε computed), over at least three runs.  The
figure is the median; every run is kept with the machine's load average (1 min) before and after
it, since the machine may be shared with other jobs.
"""
from __future__ import annotations

import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from followme_msgs_py.env import ensure_localhost_discovery

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(ROOT, "bench", "results")
MIN_RUNS = 3


def machine() -> dict:
    """Cores, CPU model, Python and platform, and the load average now (1, 5, 15 min)."""
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), cpu)
    except OSError:
        pass
    return {"nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(),
            "platform": platform.platform(), "loadavg": [round(x, 2) for x in os.getloadavg()]}


def followme_command() -> list[str]:
    """The installed ``followme`` command of this interpreter's environment (as a user runs it)."""
    exe = os.path.join(os.path.dirname(sys.executable), "followme")
    return [exe] if os.path.exists(exe) else [sys.executable, "-c",
                                              "import sys; from followme_nodes.cli import main; sys.exit(main())"]


def bench_env() -> dict[str, str]:
    """The environment of a measured process: DDS discovery on loopback, no stray BLAS threads."""
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    ensure_localhost_discovery(env)
    return env


@dataclass
class Run:
    """One whole-process run: wall time (s), its peak RSS (MB), its exit code, load before/after."""

    wall_s: float
    peak_rss_mb: float
    returncode: int
    load_before: float
    load_after: float
    stdout: str = field(default="", repr=False)
    stderr: str = field(default="", repr=False)


def run_process(cmd: list[str], env: dict[str, str] | None = None, cwd: str = ROOT) -> Run:
    """Start ``cmd``, wait for its exit; wall time from just before the start to just after the exit."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, cwd=cwd, env=env or bench_env(), stdout=out, stderr=err, text=True)
        _, status, usage = os.wait4(p.pid, 0)  # this child's own rusage: its peak RSS (KiB on Linux)
        wall = time.perf_counter() - t0
        load1 = os.getloadavg()[0]
        p.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return Run(wall_s=wall, peak_rss_mb=round(usage.ru_maxrss / 1024.0, 1), returncode=p.returncode,
                   load_before=round(load0, 2), load_after=round(load1, 2), stdout=out.read(), stderr=err.read())


def last_json_object(text: str) -> dict:
    """The JSON object a ``--json`` command printed (it may print other lines after it)."""
    end = text.rindex("}") + 1
    depth = 0
    for i in range(end - 1, -1, -1):
        depth += {"}": 1, "{": -1}.get(text[i], 0)
        if depth == 0:
            return json.loads(text[i:end])
    raise ValueError("no JSON object in the output")


@dataclass
class Figure:
    """One benchmark figure: the median of its runs, judged against its goal."""

    name: str
    unit: str
    median: float
    runs: list[float]
    loads: list[list[float]]
    goal: float | None = None
    higher_is_better: bool = True
    command: str = ""
    detail: dict = field(default_factory=dict)

    @property
    def met(self) -> bool | None:
        """Goal met on the median; None without a goal or with fewer than MIN_RUNS runs (not judged)."""
        if self.goal is None or len(self.runs) < MIN_RUNS:
            return None
        return self.median >= self.goal if self.higher_is_better else self.median <= self.goal

    def as_dict(self) -> dict:
        return {**asdict(self), "met": self.met}


def figure(name: str, unit: str, values: list[float], runs: list[Run], goal: float | None = None, *,
           higher_is_better: bool = True, command: str = "", detail: dict | None = None) -> Figure:
    """A :class:`Figure` from per-run values (each run's load kept beside its value)."""
    return Figure(name=name, unit=unit, median=round(statistics.median(values), 3),
                  runs=[round(v, 3) for v in values], loads=[[r.load_before, r.load_after] for r in runs],
                  goal=goal, higher_is_better=higher_is_better, command=command, detail=detail or {})


def repeat(times: int, measure: Callable[[], Run]) -> list[Run]:
    """``measure`` run ``times`` times, one after the other (below MIN_RUNS the figure is not judged)."""
    return [measure() for _ in range(max(1, times))]


def write_results(name: str, doc: dict, out: str | None = None) -> str:
    """Write ``bench/results/<name>.json`` (or ``out``) and return its path."""
    path = out or os.path.join(RESULTS, f"{name}.json")
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        json.dump(doc, f, indent=1)
        f.write("\n")
    return path


def commit() -> str | None:
    """The repository's HEAD (short), with ``+dirty`` when the work tree has changes (the
    benchmarks' own results, ``bench/results/``, are not code and do not count)."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".",
                                ":(exclude)bench/results"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("+dirty" if dirty else "")


def flight_figure(n: int, args: list[str], goal: float | None, times: int, env: dict[str, str] | None = None) -> dict:
    """``times`` runs of ``followme fly ARGS --json --bag TMP`` with N UAVs, each timed as a whole
    process: the RTF figure (the flight's own simulated seconds / the wall time from outside)."""
    flights: list[dict] = []

    def once() -> Run:
        with tempfile.TemporaryDirectory() as tmp:
            bag = os.path.join(tmp, "bench.mcap")
            run = run_process(followme_command() + args + ["--json", "--bag", bag], env=env)
            if run.returncode not in (0, 1):
                raise SystemExit(f"followme fly failed (exit {run.returncode}): {run.stderr.strip()[-500:]}")
            summary = last_json_object(run.stdout)
            flights.append({"sim_s": summary["sim_time_s"], "wall_s": round(run.wall_s, 3), "ok": summary["ok"],
                            "engine_reported_wall_s": summary["wall_time_s"], "collisions": summary["collisions"],
                            "peak_rss_mb": run.peak_rss_mb, "bag_mb": round(os.path.getsize(bag) / 1e6, 2)})
        return run

    runs = repeat(times, once)
    return figure(f"RTF, N = {n}", "x", [f["sim_s"] / f["wall_s"] for f in flights], runs, goal,
                  command="followme " + " ".join(args) + " --json --bag X.mcap",
                  detail={"n": n, "flights": flights}).as_dict()
