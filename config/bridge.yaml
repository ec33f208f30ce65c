# The MAVLink bridge node (followme_nodes bridge): one autopilot as a FollowMe vehicle interface.
#   ros2 run followme_nodes bridge --ros-args -r __node:=bridge1 --params-file config/bridge.yaml
/**:
  ros__parameters:
    connection: tcp:127.0.0.1:5770   # pymavlink URL (udpin:, udpout:, tcp:, tcpin:, serial /dev/ttyACM0:BAUD)
    uav_id: 1                    # FollowMe UAV id: topics under /uav{id}/
    target_system: 0             # autopilot MAVLink system id (SYSID_THISMAV); 0 = uav_id
    autopilot: ardupilot         # ardupilot (Copter, GUIDED) or px4 (OFFBOARD)
    heartbeat_timeout_s: 3.0     # no autopilot HEARTBEAT for this long: link lost
    origin: [0.0]                # mission origin [lat deg, lon deg, alt m]; [0.0]: from /followme/origin
    rate_hz:
      global_position_int: 10.0  # stream rate requested with MAV_CMD_SET_MESSAGE_INTERVAL, Hz
