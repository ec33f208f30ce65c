name: table2
description: "Paper Table 2 / Figure 17: linear, matrix, circle; 9 UAVs, 50 m, 1 s"
grid:
  formation: [linear, matrix, circle]
  uavs: [9]
  distance: [50]
  period: [1.0]
  controller: [paper, predictive]
  loss: [wifi_5ghz]
  firmware: [arducopter-3.5, arducopter-4.7]
  seed: [1]
fixed:
  telemetry-hz: 4     # ArduSim reads each SITL at 4 Hz
  speed: 10           # ArduSim sets 10 m/s with DO_CHANGE_SPEED (the paper text says 15; see docs)
  dt: 0.02            # the 3.5 profile needs the 50 Hz step (docs/vehicle-model.md)
engine: batch
out: paper            # all paper grids share sweeps/paper/: common runs fly once
