summary: "Scenario A at 320 x 180 and 20 s: every command's example runs in seconds"
extends: scenario_a
name: quick
duration_s: 20.0
cameras:
  - name: ipm
    mount: {kind: auger, along_tube: 0.7, radial_deg: 0.0, pitch_deg: 24.0}
    width_px: 320
    height_px: 180
    hfov_deg: 130.0
    baseline_m: 0.20
    imaging:
      noise: {shot_noise: hybrid}
