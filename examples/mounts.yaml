# Candidate IPM camera mounts for `grainsim placement --mounts examples/mounts.yaml`.
mounts:
  - {kind: auger, along_tube: 0.5, radial_deg: 0.0, pitch_deg: 24.0}
  - {kind: auger, along_tube: 0.9, radial_deg: 0.0, pitch_deg: 24.0}
