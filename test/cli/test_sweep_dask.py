"""``followme sweep --executor dask``: the grid on a Dask LocalCluster of 2 workers on 127.0.0.1,
row for row the results of ``--jobs 2``, and resumable."""
from __future__ import annotations

import csv

import pytest

pytest.importorskip("distributed")

from followme_nodes.cli import main  # noqa: E402

GRID = ["--uavs", "4", "--formation", "linear,matrix", "--seed", "1,2", "--duration", "40", "--dt", "0.05",
        "--no-progress"]
# what depends on the host and the hour, not on the flight
VOLATILE = {"wall_time_s", "real_time_factor", "finished_at", "bag"}


def _rows(out) -> dict[str, dict[str, str]]:
    with open(out / "results.csv", newline="") as f:
        return {r["id"]: {k: v for k, v in r.items() if k not in VOLATILE} for r in csv.DictReader(f)}


@pytest.mark.slow
def test_dask_sweep_matches_local_processes_and_resumes(tmp_path, capsys):
    local, dask = tmp_path / "local", tmp_path / "dask"
    assert main(["sweep", *GRID, "--jobs", "2", "--out", str(local)]) == 0
    # first half on the cluster, then the whole grid: the finished runs are skipped
    assert main(["sweep", *GRID[:4], "--seed", "1", *GRID[6:], "--executor", "dask", "--jobs", "2",
                 "--out", str(dask)]) == 0
    assert len(_rows(dask)) == 2
    capsys.readouterr()
    assert main(["sweep", *GRID, "--executor", "dask", "--jobs", "2", "--out", str(dask)]) == 0
    assert "2 run, 2 already done, 0 failed, of 4" in capsys.readouterr().err
    a, b = _rows(local), _rows(dask)
    assert len(a) == 4 and a == b  # same ids, same sigma / epsilon / collisions / sim time, row for row
    assert all(r["status"] == "done" and r["ok"] == "true" and r["epsilon_mean"] for r in b.values())
    for run_id in a:  # and the same recorded flight, message for message
        assert _messages(local / "runs" / f"{run_id}.mcap") == _messages(dask / "runs" / f"{run_id}.mcap")


def _messages(path) -> list[tuple[str, int, bytes | int]]:
    """Every recorded message; a protocol frame by its size only (each flight signs its frames with
    a key of its own, so their authentication tags differ from run to run)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [(ch.topic, m.log_time, len(m.data) if "/protocol_" in ch.topic else m.data)
                for _s, ch, m in make_reader(f).iter_messages(log_time_order=True)]


def test_local_cluster_binds_to_loopback():
    from followme_nodes.sweep_dask import local_cluster

    cluster = local_cluster(2)
    try:
        from distributed import Client

        with Client(cluster) as c:
            c.wait_for_workers(2, timeout=60)
            addresses = [cluster.scheduler_address, *c.scheduler_info()["workers"]]
        assert len(addresses) == 3 and all(a.startswith("tcp://127.0.0.1:") for a in addresses)
    finally:
        cluster.close()


def test_unreachable_scheduler_is_one_line(tmp_path, capsys):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    rc = main(["sweep", "--uavs", "3", "--duration", "20", "--executor", "dask", "--scheduler",
               f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "x"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}" in err and "\n" not in err


def test_scheduler_needs_the_dask_executor(tmp_path, capsys):
    assert main(["sweep", "--uavs", "3", "--scheduler", "tcp://127.0.0.1:1", "--out", str(tmp_path)]) == 2
    assert "--scheduler goes with --executor dask" in capsys.readouterr().err


def test_flights_on_one_host_get_distinct_ros_domains():
    from followme_nodes.sweep_dask import host_domain

    with host_domain(200) as a, host_domain(200) as b:
        assert a != b and {a, b} <= set(range(200, 240))
    with host_domain(200) as c:
        assert c == 200  # released with the flight
