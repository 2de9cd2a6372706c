summary: "Day: sun at 45 deg elevation behind-left of the camera, shadows, sky ambient"
kind: day
sun_azimuth_deg: 135.0     # chosen
sun_elevation_deg: 45.0    # chosen
sun_radiance: 1.0
sky_radiance: 0.25         # chosen: sky fill about a quarter of direct sun
fog_density_per_m: 0.0
lamp_radiance: 0.0
lamp_cone_deg: 35.0
