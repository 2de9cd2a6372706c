summary: "Reference unload of seed 3.1.3: S660 into an empty Parker 1348, long dwell at the front, then to the back"
extends: null
name: default
description: >-
  Continuous unload from a John Deere S660 into a Parker 1348 at 3.8 bu/s for 384 s;
  the auger dwells at the front until the pile spills over the front rim, then moves back.
seed: 0
duration_s: 384.0
cart: parker_1348
combine: s660
tractor: 8345r_ivt
grain: corn
initial_fill:
  kind: empty
fill:
  cell_m: 0.085
  dt_s: 0.2
unload:
  waypoints: [[0.0, 2.5], [250.0, 2.5], [384.0, -3.5]]  # chosen: front dwell spills near 220-230 s (seed Fig. 3.6)
  boot_y_m: -1.0     # chosen: the stream then lands near the cart's centre line
  boot_z_m: 3.85     # seed section 3.1.3
  flow_bu_s: 3.8     # seed section 3.1.3
  start_s: 0.0
  stop_s: 384.0
