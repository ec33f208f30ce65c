"""Hosts of a swarm on one machine: one Linux network namespace per host, joined by veth pairs
and a bridge, all inside a private outer network namespace (and a private mount namespace for
``ip netns``), so no real interface is touched and nothing outlives the run.

:func:`run_isolated` runs a Python script inside a fresh ``unshare -n -m`` (the test process
stays where it is); inside, :func:`make_hosts` builds the namespaces and :func:`host_cmd` is the
command prefix that runs a program on one of them.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys

SUBNET = "10.77.0"


def capability() -> str | None:
    """None if this machine lets us build the namespaces, else why not."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip (iproute2) is not installed"
    probe = ("set -e; ip link set lo up; ip link add fmbr0 type bridge; mkdir -p /run/netns; "
             "mount -t tmpfs fmnetns /run/netns; ip netns add fmprobe; "
             "ip link add fmv0 type veth peer name eth0 netns fmprobe; ip netns exec fmprobe ip link set lo up")
    r = subprocess.run(["unshare", "-n", "-m", "--propagation", "private", "sh", "-c", probe],
                       capture_output=True, text=True, timeout=30)
    if r.returncode != 0:
        return f"network namespaces are not available here: {r.stderr.strip().splitlines()[-1:] or r.returncode}"
    return None


def run_isolated(script: str, *args: str, timeout: float = 300.0,
                 env: dict | None = None) -> subprocess.CompletedProcess:
    """Run ``python script args`` in a new network + mount namespace (private propagation)."""
    return subprocess.run(["unshare", "-n", "-m", "--propagation", "private", sys.executable, script, *args],
                          capture_output=True, text=True, timeout=timeout, env=env)


def _sh(*cmd: str) -> None:
    subprocess.run(cmd, check=True, capture_output=True)


def make_hosts(names: list[str]) -> dict[str, str]:
    """Inside :func:`run_isolated`: one namespace per name on a bridge; {name: IPv4 address}."""
    _sh("ip", "link", "set", "lo", "up")
    os.makedirs("/run/netns", exist_ok=True)
    _sh("mount", "-t", "tmpfs", "fmnetns", "/run/netns")  # private mount namespace: the host's stays as it is
    _sh("ip", "link", "add", "fmbr0", "type", "bridge")
    _sh("ip", "link", "set", "fmbr0", "up")
    out = {}
    for k, name in enumerate(names):
        ip = f"{SUBNET}.{k + 1}"
        _sh("ip", "netns", "add", name)
        _sh("ip", "link", "add", f"fmv{k}", "type", "veth", "peer", "name", "eth0", "netns", name)
        _sh("ip", "link", "set", f"fmv{k}", "master", "fmbr0", "up")
        for cmd in (["ip", "addr", "add", f"{ip}/24", "dev", "eth0"], ["ip", "link", "set", "eth0", "up"],
                    ["ip", "link", "set", "lo", "up"]):
            _sh("ip", "netns", "exec", name, *cmd)
        out[name] = ip
    return out


def host_cmd(name: str) -> list[str]:
    """The command prefix that runs a program on host ``name``."""
    return ["ip", "netns", "exec", name]


def write_profiles(hosts: dict[str, str], folder: str, domain_id: int) -> dict[str, dict[str, str]]:
    """Each host's Fast DDS profile (unicast peers = every other host) and environment."""
    from followme_msgs_py.dds_profile import profile_env, unicast_profile

    envs = {}
    for name, ip in hosts.items():
        path = os.path.join(folder, f"{name}.xml")
        with open(path, "w") as f:
            f.write(unicast_profile(ip, list(hosts.values()), domain_id))
        envs[name] = {**profile_env(path), "ROS_DOMAIN_ID": str(domain_id)}
    return envs
