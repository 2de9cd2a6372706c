summary: "Dusk with dust: low sun facing the auger camera, far brighter than the cart (seed Fig. 3.30)"
kind: dusk_dust
sun_azimuth_deg: 90.0      # chosen: sun on the cart's far (+y) side, facing the auger camera
sun_elevation_deg: 6.0     # chosen: low sun
sun_radiance: 1.0
sky_radiance: 0.08         # chosen: dim sky, so shadowed surfaces are dark
fog_density_per_m: 0.004   # chosen: haze
lamp_radiance: 0.0
lamp_cone_deg: 35.0
