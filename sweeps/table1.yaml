name: table1
description: "Paper Table 1 / Figure 16: matrix, 9 UAVs, 75 m, Coordinates period 250..2000 ms"
grid:
  formation: [matrix]
  uavs: [9]
  distance: [75]
  period: [0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0]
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
