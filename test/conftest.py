"""Test-wide isolation: DDS on loopback, one ROS domain per pytest-xdist worker."""
import os

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
if os.environ.get("FOLLOWME_ALLOW_REMOTE_DDS") != "1":
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
_worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
_index = int("".join(ch for ch in _worker if ch.isdigit()) or 0)
# Domains 40+ keep clear of the default domain 0 used by anything else on the machine.
os.environ["ROS_DOMAIN_ID"] = str(40 + (os.getpid() % 20) * 4 + _index % 4)
