"""A swarm across hosts: the Fast DDS profile of one host, with unicast discovery and no multicast.

Each vehicle's companion computer (and the ground station) runs one DDS participant bound to the
one address the user names: DDS over UDPv4 only (no shared memory, no other interface), its
discovery traffic on a fixed unicast port of that address, and the other hosts of the swarm as
its initial peers.  No multicast is sent or listened to, so it works over Wi-Fi links that drop
multicast, and discovery never leaves the named interface.

    python -m followme_msgs_py.dds_profile --address 192.168.50.11 \\
        --peer 192.168.50.10 --peer 192.168.50.12 > followme_dds.xml
    export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/followme_dds.xml
    export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT FOLLOWME_ALLOW_REMOTE_DDS=1

(``SYSTEM_DEFAULT``: the RMW applies no discovery range of its own, the profile decides.)
"""
from __future__ import annotations

import argparse
import ipaddress
import sys
from xml.sax.saxutils import escape

PROFILE_NAME = "followme_unicast"
TRANSPORT_ID = "followme_udp"


def discovery_port(domain_id: int) -> int:
    """The RTPS well-known unicast metatraffic port of participant 0 on ``domain_id``
    (PB 7400 + DG 250 × domain + d1 10): every host listens for discovery there."""
    if not 0 <= int(domain_id) <= 232:
        raise ValueError(f"ROS domain id {domain_id} is outside 0..232")
    return 7400 + 250 * int(domain_id) + 10


def _ip(text: str) -> str:
    try:
        return str(ipaddress.IPv4Address(text))
    except ValueError:
        raise ValueError(f"{text!r} is not an IPv4 address") from None


def _locator(address: str, port: int | None = None) -> str:
    p = f"<port>{port}</port>" if port is not None else ""
    return f"<locator><udpv4><address>{escape(address)}</address>{p}</udpv4></locator>"


def unicast_profile(address: str, peers: list[str], domain_id: int = 0) -> str:
    """The Fast DDS XML profile (default participant profile) of the host at ``address``."""
    own = _ip(address)
    others = [_ip(p) for p in peers if _ip(p) != own]
    port = discovery_port(domain_id)
    peer_list = "".join(_locator(p, port) for p in others)
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- followme: one host of a swarm; UDPv4 on {own} only, unicast discovery, no multicast -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>{TRANSPORT_ID}</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>{own}</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="{PROFILE_NAME}" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>{TRANSPORT_ID}</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <metatrafficUnicastLocatorList>{_locator(own, port)}</metatrafficUnicastLocatorList>
          <initialPeersList>{peer_list}</initialPeersList>
        </builtin>
        <defaultUnicastLocatorList>{_locator(own)}</defaultUnicastLocatorList>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


def profile_env(profile_path: str) -> dict[str, str]:
    """The environment of a process that uses the profile at ``profile_path``."""
    return {"FASTRTPS_DEFAULT_PROFILES_FILE": str(profile_path), "ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT",
            "FOLLOWME_ALLOW_REMOTE_DDS": "1", "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m followme_msgs_py.dds_profile",
                                 description="Print the Fast DDS profile of one swarm host (unicast discovery).")
    ap.add_argument("--address", required=True, help="this host's IPv4 address (the only one DDS uses)")
    ap.add_argument("--peer", action="append", default=[], help="another host's IPv4 address (repeat)")
    ap.add_argument("--domain", type=int, default=0, help="ROS_DOMAIN_ID (default %(default)s)")
    a = ap.parse_args(argv)
    try:
        sys.stdout.write(unicast_profile(a.address, a.peer, a.domain))
    except ValueError as exc:
        print(f"dds_profile: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
