summary: "Scenario A in a field that moves: rough ground, a swinging cart, a shaking auger, wind 3 m/s, light dust, motion blur"
extends: scenario_a
name: field_day
description: >-
  Scenario A (seed 5.2.3) with the field's disturbances of seed sections 5.2 and 6.1 on:
  the vehicles ride rough stubble, the cart swings on its hitch behind a weaving tractor,
  the auger shakes while it pours, a 3 m/s wind carries the light dust the unload raises,
  and the IPM camera's images are blurred by its motion over the exposure.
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
  emission_per_m3: 2.0e+6    # chosen: light dust, ~300 per m³ over the cart
  wind_mps: [-3.0, 0.0]      # a 3 m/s headwind: the dust drifts back along the cart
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
