"""The sweep runner: a :class:`followme_sim.sweep.Grid`'s runs flown as independent ``followme fly``
subprocesses, ``jobs`` at a time.

:class:`Campaign` runs them (``followme fly ... --bag runs/<id>.mcap --json``) and appends one CSV
row per finished run (:class:`followme_sim.sweep.ResultsTable`: one ``write`` on an O_APPEND
descriptor, then fsync), so an interrupted campaign loses nothing it finished.  A run whose bag and
row both exist is skipped; a run that failed (no summary) is retried.
"""
from __future__ import annotations

import ctypes
import json
import os
import pathlib
import shlex
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from tqdm import tqdm

from followme_msgs_py.env import ensure_localhost_discovery
from followme_sim.sweep import ResultsTable, Run, bag_path, markdown_summary, row_from_summary


def followme_command() -> list[str]:
    """How to start ``followme`` from this interpreter (the venv's entry point if there is one)."""
    exe = pathlib.Path(sys.executable).parent / "followme"
    if exe.exists():
        return [str(exe)]
    found = shutil.which("followme")
    if found:
        return [found]
    return [sys.executable, "-c", "import sys; from followme_nodes.cli import main; sys.exit(main())"]


def command_line(run: Run, out: str | os.PathLike, program: str = "followme") -> str:
    """The shell command of one run (for a cluster scheduler); paths relative to ``out``'s parent."""
    bag = pathlib.Path(out) / "runs" / f"{run.id}.mcap"
    return " ".join(shlex.quote(a) for a in [program, *run.fly_args(bag)])


def parse_fly_output(text: str) -> dict | None:
    """The JSON summary ``followme fly --json`` prints before its ``bag:`` line, or None."""
    start = text.find("{")
    if start < 0:
        return None
    try:
        obj, _end = json.JSONDecoder().raw_decode(text[start:])
    except json.JSONDecodeError:
        return None
    return obj if isinstance(obj, dict) else None


def _write_atomic(path: pathlib.Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)



# --- the runner --------------------------------------------------------------------------------

def _set_pdeathsig() -> None:  # pragma: no cover - runs in the child
    """Linux: the child gets SIGTERM if the campaign process dies (even by SIGKILL)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except Exception:
        pass


class _Stop(Exception):
    """SIGTERM / SIGHUP on the campaign: stop like Ctrl-C."""


@dataclass
class CampaignReport:
    total: int
    skipped: int = 0
    done: int = 0
    failed: int = 0
    interrupted: bool = False
    failures: list[str] = field(default_factory=list)


class Campaign:
    """Run ``runs`` into ``out`` (``runs/<id>.mcap`` + ``.out``/``.err``, ``results.csv``, ``results.md``)."""

    def __init__(self, runs: Sequence[Run], out: str | os.PathLike, jobs: int | None = None,
                 program: list[str] | None = None, title: str = "Sweep results", progress: bool = True,
                 ros_domain_base: int = 60, env: dict[str, str] | None = None) -> None:
        self.runs = list(runs)
        self.out = pathlib.Path(out)
        self.jobs = max(1, int(jobs or os.cpu_count() or 1))
        self.program = program or followme_command()
        self.title = title
        self.progress = progress
        self.ros_domain_base = ros_domain_base
        self.env = dict(os.environ if env is None else env)
        ensure_localhost_discovery(self.env)
        self.env.setdefault("PYTHONUNBUFFERED", "1")
        for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            self.env.setdefault(var, "1")  # one core per run: --jobs is the parallelism
        self.table = ResultsTable(self.out / "results.csv")
        self.md_path = self.out / "results.md"

    def pending(self) -> tuple[list[Run], int]:
        """Runs still to fly, and how many are already finished (bag and a 'done' row exist)."""
        rows = self.table.rows()
        todo, skipped = [], 0
        for run in self.runs:
            row = rows.get(run.id)
            if row is not None and row.get("status") == "done" and bag_path(self.out, run).exists():
                skipped += 1
            else:
                todo.append(run)
        return todo, skipped

    def write_markdown(self) -> None:
        # the whole folder's table: several grids may share one output folder (and its runs)
        rows = list(self.table.rows().values())
        _write_atomic(self.md_path, markdown_summary(rows, f"Sweep results: {self.out.name}"))

    def _start(self, run: Run, slot: int) -> subprocess.Popen:
        bag = bag_path(self.out, run)
        for stale in (bag, bag.with_suffix(".mcap.tmp")):
            if stale.exists():
                stale.unlink()
        env = dict(self.env)
        if run.engine == "ros":  # concurrent ROS graphs must not hear each other
            env["ROS_DOMAIN_ID"] = str(self.ros_domain_base + slot)
        stdout = open(bag.with_suffix(".out"), "w")
        stderr = open(bag.with_suffix(".err"), "w")
        try:
            proc = subprocess.Popen([*self.program, *run.fly_args(bag)], stdout=stdout, stderr=stderr,
                                    stdin=subprocess.DEVNULL, env=env, start_new_session=True,
                                    preexec_fn=_set_pdeathsig if sys.platform.startswith("linux") else None)
        finally:
            stdout.close()
            stderr.close()
        return proc

    def _finish(self, run: Run, rc: int) -> bool:
        bag = bag_path(self.out, run)
        text = bag.with_suffix(".out").read_text() if bag.with_suffix(".out").exists() else ""
        summary = parse_fly_output(text) if rc in (0, 1) else None
        if summary is not None and not bag.exists():
            summary = None
        self.table.append(row_from_summary(run, summary, rc, bag))
        return summary is not None

    @staticmethod
    def _longest_first(todo: Sequence[Run]) -> list[Run]:
        """Longest first (UAVs / step x flight), so the last runs to finish are short ones."""
        cost = {r.id: r.mission().uavs / r.mission().dt_s * (r.mission().duration_s or 700.0) for r in todo}
        return sorted(todo, key=lambda r: -cost[r.id])

    def _bar(self, skipped: int):
        if not self.progress:
            return None
        return tqdm(total=len(self.runs), initial=skipped, unit="run", desc=self.title[:30], dynamic_ncols=True)

    def run(self) -> CampaignReport:
        (self.out / "runs").mkdir(parents=True, exist_ok=True)
        todo, skipped = self.pending()
        report = CampaignReport(total=len(self.runs), skipped=skipped)
        queue = self._longest_first(todo)
        bar = self._bar(skipped)
        running: dict[int, tuple[Run, subprocess.Popen]] = {}  # slot -> run
        old = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}

        def _raise(_signum, _frame):
            raise _Stop()

        for s in old:
            signal.signal(s, _raise)
        try:
            while queue or running:
                for slot in range(self.jobs):
                    if slot not in running and queue:
                        run = queue.pop(0)
                        running[slot] = (run, self._start(run, slot))
                finished = [(slot, run, proc.returncode) for slot, (run, proc) in running.items()
                            if proc.poll() is not None]
                for slot, run, rc in finished:
                    del running[slot]
                    if self._finish(run, rc):
                        report.done += 1
                    else:
                        report.failed += 1
                        err = bag_path(self.out, run).with_suffix(".err")
                        report.failures.append(f"{run.id} (exit {rc}; see {err})")
                    self.write_markdown()
                    if bar is not None:
                        bar.update(1)
                        bar.set_postfix(failed=report.failed, refresh=False)
                if not finished:
                    time.sleep(0.05)
        except (KeyboardInterrupt, _Stop):
            report.interrupted = True
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            for _slot, (_run, proc) in running.items():  # unfinished runs: stop them, they leave no row
                if proc.poll() is None:
                    try:
                        os.killpg(proc.pid, signal.SIGTERM)
                    except ProcessLookupError:
                        pass
            for _slot, (run, proc) in running.items():
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
                if proc.returncode in (0, 1) and parse_fly_output(
                        bag_path(self.out, run).with_suffix(".out").read_text()) is not None:
                    self._finish(run, proc.returncode)  # it finished as we stopped: keep it
                    report.done += 1
            if bar is not None:
                bar.close()
            self.write_markdown()
        return report
