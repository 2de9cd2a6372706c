summary: "field_day in heavy corn dust with the wind blowing the dust toward the IPM camera"
extends: scenario_a
name: field_dust
description: >-
  field_day in the "excessive dust" of seed section 6.1: heavy corn dust rises where the
  stream lands once the auger starts, and a 3 m/s wind from the cart's far side carries it
  toward the combine and the IPM camera, whose lens gathers dirt from it.
terrain:
  roughness_m: 0.04          # chosen: rutted stubble, a few centimetres of relief
  correlation_length_m: 6.0  # chosen: about a wheel track's length of correlation
  seed: 1
articulation:
  enabled: true
  weave_m: 0.3               # chosen: a driver holding the cart alongside to ±0.3 m
  weave_wavelength_m: 60.0   # chosen: one correction every half minute at 4 mph
  seed: 1
vibration:                   # chosen: the seed gives no figures for the auger's vibration
  seed: 1
  modes:
    - {amplitude_deg: 0.25, frequency_hz: 3.2, axis: vertical}   # tube bending, first mode
    - {amplitude_deg: 0.15, frequency_hz: 1.8, axis: lateral}    # tube swaying on its pivot
    - {amplitude_deg: 0.05, frequency_hz: 11.0, axis: vertical}  # engine and threshing drive
rising_dust:
  emission_per_m3: 2.0e+7    # chosen: heavy dust, ~3000 per m³ over the cart (evaluate-frames' dusty air)
  wind_mps: [0.0, -3.0]      # 3 m/s from the cart's far side toward the combine and camera
  lens_dirt_per_dose: 0.015  # chosen: ~3000 motes on the lens by the end (evaluate-frames' dusty lens)
cameras:
  - name: ipm                 # the IPM stereo camera on the auger (seed 5.2.1), as in scenario_a
    mount: {kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}
    width_px: 1280
    height_px: 720
    hfov_deg: 130.0
    baseline_m: 0.20
    imaging:
      noise: {shot_noise: hybrid}
      motion_blur: {method: velocity}   # the cheap blur (benchmark realism gives its error)
