"""A sweep's runs on a Dask distributed cluster: ``followme sweep --executor dask``.

Each run is one Dask task that starts the very ``followme fly ... --json`` command a local sweep
starts (:meth:`Run.fly_args`), on a worker, with the worker's own ``followme``; the bag goes to
``OUT/runs/<id>.mcap`` where the worker writes it.  The campaign process (the Dask client) keeps
everything else as a local sweep does: which runs are pending (resume), the one ``results.csv`` row
per finished run appended and flushed there, ``results.md``.  So OUT must be a folder that every
worker sees at the same path (the shared file system of a cluster); a run whose bag the client
cannot see is a failed run saying so.

Without a scheduler address a :class:`distributed.LocalCluster` of ``jobs`` single-threaded
worker processes, bound to 127.0.0.1, is started for the sweep and closed after it.
"""
from __future__ import annotations

import contextlib
import os
import subprocess
import tempfile
from collections.abc import Iterator, Sequence
from typing import Any

from followme_sim.sweep import Run, bag_path

from .sweep_runner import Campaign, CampaignReport, followme_command

DOMAIN_SLOTS = 40  # ROS engine runs on one host: at most this many at a time, each on its own DDS domain


@contextlib.contextmanager
def host_domain(base: int) -> Iterator[int]:
    """A ROS domain no other flight of this host's sweeps holds (an flock per domain in the temp dir)."""
    import fcntl

    for domain in range(base, base + DOMAIN_SLOTS):
        f = open(os.path.join(tempfile.gettempdir(), f"followme-sweep-domain-{domain}.lock"), "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        try:
            yield domain
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
            f.close()
        return
    raise RuntimeError(f"every ROS domain {base}..{base + DOMAIN_SLOTS - 1} of this host is taken by a flight")


def fly_on_worker(fly_args: list[str], env: dict[str, str], out_file: str, err_file: str,
                  domain_base: int, ros: bool) -> int:
    """Run one ``followme fly`` on this Dask worker; stdout/stderr into the run's files; its exit code."""
    env = {**os.environ, **env}
    with contextlib.ExitStack() as stack:
        if ros:  # concurrent ROS graphs on one host must not hear each other
            env["ROS_DOMAIN_ID"] = str(stack.enter_context(host_domain(domain_base)))
        with open(out_file, "w") as out, open(err_file, "w") as err:
            return subprocess.call([*followme_command(), *fly_args], stdout=out, stderr=err,
                                   stdin=subprocess.DEVNULL, env=env, start_new_session=True)


def local_cluster(workers: int) -> Any:
    """A LocalCluster of ``workers`` single-threaded processes on 127.0.0.1, no dashboard."""
    from distributed import LocalCluster

    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address=None, worker_dashboard_address=None, silence_logs=40)


class DaskCampaign(Campaign):
    """:class:`Campaign` whose runs are Dask tasks on the scheduler at ``scheduler`` (None: a LocalCluster)."""

    def __init__(self, runs: Sequence[Run], out: str | os.PathLike, jobs: int | None = None,
                 scheduler: str | None = None, **kw: Any) -> None:
        super().__init__(runs, out, jobs=jobs, **kw)
        self.scheduler = scheduler

    def _env_for_workers(self) -> dict[str, str]:
        """The variables a run needs wherever it runs (not the client's whole environment)."""
        keep = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "PYTHONUNBUFFERED", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                "MKL_NUM_THREADS", "FOLLOWME_ALLOW_REMOTE_DDS")
        return {k: self.env[k] for k in keep if k in self.env}

    def run(self) -> CampaignReport:
        from distributed import Client, as_completed

        (self.out / "runs").mkdir(parents=True, exist_ok=True)
        todo, skipped = self.pending()
        report = CampaignReport(total=len(self.runs), skipped=skipped)
        if not todo:
            self.write_markdown()
            return report
        cluster = None if self.scheduler else local_cluster(self.jobs)
        try:
            client = Client(self.scheduler or cluster, timeout="20s")
        except OSError as exc:
            if cluster is not None:
                cluster.close()
            raise OSError(f"cannot reach the Dask scheduler at {self.scheduler}: {exc}") from None
        bar = self._bar(skipped)
        futures: dict[Any, Run] = {}
        try:
            env = self._env_for_workers()
            for run in self._longest_first(todo):
                bag = bag_path(self.out, run)
                for stale in (bag, bag.with_suffix(".mcap.tmp")):
                    if stale.exists():
                        stale.unlink()
                f = client.submit(fly_on_worker, run.fly_args(bag.resolve()), env,
                                  str(bag.with_suffix(".out").resolve()), str(bag.with_suffix(".err").resolve()),
                                  self.ros_domain_base, run.engine == "ros", key=f"fly-{run.id}", pure=False)
                futures[f] = run
            for f in as_completed(list(futures)):
                run = futures.pop(f)
                try:
                    rc = int(f.result())
                except Exception as exc:  # the worker died or the task could not run there
                    rc = -1
                    bag_path(self.out, run).with_suffix(".err").write_text(f"dask task failed: {exc}\n")
                self._count(report, run, rc)
                self.write_markdown()
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(failed=report.failed, refresh=False)
        except KeyboardInterrupt:
            report.interrupted = True
        finally:
            for f in futures:  # unfinished runs leave no row: the next sweep runs them again
                f.cancel()
            client.close()
            if cluster is not None:
                cluster.close()
            if bar is not None:
                bar.close()
            self.write_markdown()
        return report

    def _count(self, report: CampaignReport, run: Run, rc: int) -> None:
        bag = bag_path(self.out, run)
        if rc in (0, 1) and not bag.exists():
            bag.with_suffix(".err").write_text(f"the worker wrote {bag} but this host does not see it: OUT must be "
                                               "a folder every worker shares (same path)\n")
        if self._finish(run, rc):
            report.done += 1
        else:
            report.failed += 1
            report.failures.append(f"{run.id} (exit {rc}; see {bag.with_suffix('.err')})")

