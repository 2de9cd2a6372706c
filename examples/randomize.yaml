# Domain randomisation for `grainsim dataset --randomize examples/randomize.yaml`.
lighting:
  presets: [day, dusk_dust, overcast_rain, night]
  sun_azimuth_deg: [0, 360]
  sun_elevation_deg: [5, 60]
dust: {density_per_m3: [0, 3000]}
lens_dirt: {count: [0, 3000]}
rain: {count: [0, 20]}
initial_fill: {level_m: [0.0, 1.2]}
camera_mount: {along_tube: 0.05, radial_deg: 3.0, pitch_deg: 1.0}
