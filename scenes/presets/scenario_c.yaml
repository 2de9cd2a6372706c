summary: "Seed 5.2.3 scenario C: almost full Brandt 1020XR topped off front to back to -0.2 m"
extends: scenario_a
name: scenario_c
description: >-
  In-field test C of seed section 5.2.3: an almost full cart, front-to-back strategy,
  edge-height target -0.2 m; the auger stays off over the full front rows.
duration_s: 60.0
initial_fill:
  kind: level
  level_m: 1.45            # almost full (0.25 m below the rim)
unload:
  waypoints: [[0.0, 2.7]]  # the loop starts with the boot over the front row
controller:
  strategy: F2B
  target_m: -0.2
