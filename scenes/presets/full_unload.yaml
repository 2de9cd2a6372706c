summary: "Seed 4.2: S660 fills an empty Parker 1348 front to back in 9 rows, closed-loop movement"
extends: default
name: full_unload
description: >-
  The automatic offloading simulation of seed section 4.2: an empty Parker 1348 behind an
  8345R IVT filled from an S660 front to back, 9 rows, closed-loop H-infinity movement
  control, one continuous unload.
duration_s: 420.0          # the struck load at 3.8 bu/s takes about 340 s
unload:
  waypoints: [[0.0, 3.8]]  # the loop starts with the boot over the front row
  start_s: 0.0
  stop_s: 420.0
controller:
  strategy: F2B
  target_m: -0.3
  metric: mean             # Eq. 4.1, as in section 4.2 (ground-truth perception)
  rows: 9
  movement: closed_loop
  machine_sync: ivt3
perception:
  source: ground_truth
