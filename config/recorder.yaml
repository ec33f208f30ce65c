# The recorder node (followme_nodes recorder): every FollowMe topic into a rosbag2-compatible mcap.
#   ros2 run followme_nodes recorder --ros-args --params-file config/recorder.yaml
/recorder:
  ros__parameters:
    bag: flight.mcap             # output mcap file (overwritten)
    regex: ["/followme/.*", "/uav[0-9]+/.*", "/clock", "/tf", "/tf_static"]   # record topics matching these
    discovery_period_s: 0.5      # how often the graph is searched for new topics, wall s
