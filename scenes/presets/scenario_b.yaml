summary: "Seed 5.2.3 scenario B: as A, middle to back to front (first pass to -0.55 m)"
extends: scenario_a
name: scenario_b
description: >-
  In-field test B of seed section 5.2.3: as scenario A with the middle-to-back-to-front
  strategy; the first pass fills to -0.55 m, the second tops off to -0.3 m.
duration_s: 150.0
unload:
  waypoints: [[0.0, 0.0]]  # the loop starts with the boot over the middle
controller:
  strategy: M2B2F
  first_pass_drop_m: 0.25  # seed 5.2.3: first-pass threshold -0.55 m
