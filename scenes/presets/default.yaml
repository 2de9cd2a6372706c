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
  flow_bu_s: 3.8     # seed section 3.1.3
  start_s: 0.0
  stop_s: 384.0
ground_speed_mps: 1.788   # 4 mph (seed section 5.2.3, scenario A)
lighting: day
dust:
  density_per_m3: 0.0
  cloud_radius_m: 1.2
  particle_size_m: 0.012
cameras:
  - name: ipm                 # the IPM stereo camera on the auger (seed 5.2.1)
    mount: {kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}  # chosen: aims at the cart centre line
    width_px: 1280
    height_px: 720
    hfov_deg: 130.0           # seed section 5.2.1: IPM 130 deg field of view (taken as horizontal)
    baseline_m: 0.20          # seed section 5.2.1: 20 cm baseline
  - name: chase               # an overview from behind and above the combine
    mount: {kind: combine, xyz_m: [-14.0, 3.5, 9.0], yaw_deg: 14.0, pitch_deg: 28.0}
    width_px: 1280
    height_px: 720
    hfov_deg: 70.0
lidars:
  - name: benchmark            # the grain fill benchmark LiDAR (seed 3.1.4): on the cart,
    preset: ouster_os0_64      # 1.12 m above the rim, 65 deg view, on the unloading side
    mount: {kind: cart, xyz_m: [0.0, -1.75, 2.97], yaw_deg: 90.0, pitch_deg: 65.0}  # above the near wall's inner face (chosen)
