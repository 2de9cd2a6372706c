summary: "Seed 5.2.3 scenario A: half-full Brandt 1020XR topped off back to front to -0.3 m, 4 mph, day"
extends: default
name: scenario_a
description: >-
  In-field test A of seed section 5.2.3: S790 into a half-full Brandt 1020XR behind an
  8R340, back-to-front strategy, 0.6 m rows, edge-height target -0.3 m below the rim,
  open-loop movement control, 4 mph, day.
duration_s: 120.0          # seed Fig. 5.11: the last row fills at about 115 s
cart: brandt_1020xr
combine: s790
tractor: 8r340_pst
initial_fill:
  kind: level
  level_m: 0.85            # half full (depth 1.7 m)
unload:
  waypoints: [[0.0, -2.7]] # the loop starts with the boot over the back row
  flow_bu_s: 3.8
  start_s: 0.0
  stop_s: 120.0
controller:
  strategy: B2F
  target_m: -0.3
  metric: edge
  rows: 0
  row_length_m: 0.6        # seed 5.2.3
  movement: open_loop      # seed 5.2.3: open-loop movement control
  machine_sync: pst1       # the 8R340's PST transmission (plant fitted to section 3.2.3)
perception:
  source: stereo+fusion
  camera: ipm
  rate_hz: 5.0
cameras:
  - name: ipm                 # the IPM stereo camera on the auger (seed 5.2.1), as in default
    mount: {kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}
    width_px: 1280
    height_px: 720
    hfov_deg: 130.0
    baseline_m: 0.20
    imaging:
      noise: {shot_noise: hybrid}  # exact Poisson in the dark, Gaussian elsewhere (speed)
lidars:
  - name: benchmark
    preset: ouster_os0_64
    mount: {kind: cart, xyz_m: [0.0, -1.65, 2.82], yaw_deg: 90.0, pitch_deg: 65.0}  # 1.12 m above the rim over the near wall (seed 3.1.4)
