# The slave_group node (followme_nodes slave_group): many followers in one node, each with the
# per-vehicle topics of a slave node (large swarms).
#   ros2 run followme_nodes slave_group --ros-args -r __node:=slaves --params-file config/slave_group.yaml
/**/slaves:
  ros__parameters:
    uav_ids: [1, 2, 3, 4, 5, 6, 7, 8]   # the followers this node hosts (ids ≥ 1)
    controller: paper            # follower control law: paper, predictive or formation
    link_timeout_s: 3.0          # no Coordinates this long → hold (link lost), s
    abort_action: land           # after abort_timeout_s: land, rtl or hold
    log_transitions: false       # log every follower's state change at info level
    key_file: swarm.key          # swarm key file (followme keys new FILE; mode 0600)
