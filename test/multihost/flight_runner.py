"""Run inside :func:`netns.run_isolated`: one FollowMe flight, one process per drone, either every
process on one host (``single``) or each drone on a host of its own (``hosts``: master + slaves
in their own network namespaces, the sim, radio and recorder on a ``ground`` host), DDS over UDP
with unicast discovery.  Prints one JSON line: ok, σ̄, ε̄, counters, wall time."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

RTF = 2.0  # slow enough that a loaded 2-core machine keeps up with the node processes
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)


def mission():
    from followme_sim.mission import Mission

    # 90 s of flight up to the landing command: node processes take 30-45 s of it to set up
    return Mission(uavs=5, formation="matrix", duration_s=90.0, seed=4, loss="unrestricted")


def fly(bag: str, node_host=None) -> dict:
    from followme_nodes.launch import run_ros

    r = run_ros(mission(), bag, processes=True, rtf=RTF, progress=False, wall_timeout_s=240, node_host=node_host)
    return {"ok": r.ok, "final_states": {str(k): v for k, v in r.final_states.items()},
            "sigma": r.errors.sigma_overall.mean if r.errors else None,
            "epsilon": r.errors.epsilon_overall.mean if r.errors else None,
            "counters": {str(k): v for k, v in r.counters.items()}, "wall_s": r.wall_time_s, "notes": r.notes}


def main() -> int:
    mode, bag = sys.argv[1], sys.argv[2]
    if mode == "single":  # the whole swarm on one (isolated) host: loopback
        subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
        print("RESULT " + json.dumps(fly(bag)), flush=True)
        return 0
    if mode == "ground":  # on the ground host, with the drones' hosts given in FOLLOWME_TEST_HOSTS
        from netns import host_cmd

        envs = json.loads(os.environ["FOLLOWME_TEST_HOSTS"])
        print("RESULT " + json.dumps(fly(bag, lambda uid: (host_cmd(f"uav{uid}"), envs[f"uav{uid}"]))), flush=True)
        return 0
    from netns import host_cmd, make_hosts, write_profiles

    names = ["ground"] + [f"uav{i}" for i in range(mission().uavs)]
    hosts = make_hosts(names)
    envs = write_profiles(hosts, tempfile.mkdtemp(prefix="followme-hosts-"), int(os.environ.get("ROS_DOMAIN_ID", "0")))
    env = {**os.environ, **envs["ground"], "FOLLOWME_TEST_HOSTS": json.dumps(envs)}
    r = subprocess.run(host_cmd("ground") + [sys.executable, __file__, "ground", bag], env=env, text=True,
                       capture_output=True)
    sys.stdout.write(r.stdout)
    sys.stderr.write(r.stderr[-4000:])
    return r.returncode


if __name__ == "__main__":
    raise SystemExit(main())
