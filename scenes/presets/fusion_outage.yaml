summary: "Seed 6.3.3: F2B top-off with a 20 s camera outage (34-54 s) and a 15 % flow-estimate bias"
extends: scenario_a
name: fusion_outage
description: >-
  Section 6.3.3: the camera is lost from 34 s to 54 s while the cart is topped off front
  to back; fusion and the model-only predictor start from a flow estimate 15 % high.
duration_s: 90.0
unload:
  waypoints: [[0.0, 2.7]]
controller:
  strategy: F2B
  target_m: -0.3
perception:
  source: stereo+fusion
  outages: [[34.0, 54.0]]  # seed 6.3.3
  flow_estimate_bias: 0.15 # seed 6.3.2
