# The slave node (followme_nodes slave): one follower's FollowMe protocol.  /** matches every
# namespace, so one file serves /uav1/slave, /uav2/slave, ...; give uav_id per process.
#   ros2 run followme_nodes slave --ros-args -r __ns:=/uav3 -p uav_id:=3 --params-file config/slave.yaml
/**/slave:
  ros__parameters:
    controller: formation        # follower control law: paper, predictive or formation
    lead_time_s: 0.0             # predictive and formation laws: extra prediction horizon, s
    link_timeout_s: 3.0          # no Coordinates this long → hold (link lost), s
    abort_timeout_s: 15.0        # link lost this long → abort action, s
    abort_action: land           # after abort_timeout_s: land, rtl or hold
    slot_tolerance_m: 3.0        # horizontal slot reach tolerance, m
    status_period_s: 0.5         # broadcast a Status this often in flight, s (0: never, as the paper)
    separation_fraction: 0.5     # keep 0.5 × d from every other slave heard (0: no guard)
    key_file: swarm.key          # swarm key file (followme keys new FILE; mode 0600)
