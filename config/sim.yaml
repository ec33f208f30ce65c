# The simulator node (followme_sim sim): vehicles, radio medium and /clock.
#   python -m followme_sim.sim_node --ros-args --params-file config/sim.yaml
/sim:
  ros__parameters:
    rtf: 1.0                     # real-time factor of /clock; 0 = as fast as possible
    clock_period_s: 0.1          # sim time between /clock messages, s
    fix_rate_hz: 1.0             # NavSatFix rate, Hz of sim time
    wait_subscribers: 10         # start once /clock has this many subscribers
    wait_timeout_s: 60.0         # start anyway after this many wall seconds
    mavlink: false               # serve every vehicle as a MAVLink endpoint instead of the ROS interface
