# The master node (followme_nodes master): the leader's FollowMe protocol.
#   ros2 run followme_nodes master --ros-args -r __ns:=/uav0 --params-file config/master.yaml
#   followme fly --params-file config/master.yaml ...      (the launcher applies it to /uav0/master)
/uav0/master:
  ros__parameters:
    uav_id: 0                    # this UAV's id (the master is conventionally 0)
    formation: matrix            # linear, matrix, circle or custom
    distance_m: 75.0             # formation distance d between neighbours, m
    altitude_m: 20.0             # the slaves' take-off / flight altitude, m above the origin
    follow_altitude_m: 0.0       # master altitude at which Follow me starts, m (0: 90 % of altitude_m)
    period_s: 1.0                # Coordinates broadcast period, s
    auto_setup: true             # start the setup by itself (off: wait for ~/setup)
    expected_slaves: 8           # start the setup once this many slaves said Hello (0: no count)
    discovery_timeout_s: 60.0    # with auto_setup: go on with the slaves heard after this long, s
    auto_start: true             # start Taking off as soon as every slave is Ready
    land_on_vehicle_land: true   # land the swarm when the master's vehicle comes down
    origin: [39.725298, -0.733694, 393.62]   # mission origin WGS84 [lat deg, lon deg, alt m]
    status_timeout_s: 2.0        # report a slave lost after this long without its Status, s (0: never)
    accept_joins: true           # give a slave that says Hello in Follow me a free slot
    key_file: swarm.key          # swarm key file (followme keys new FILE; mode 0600)
