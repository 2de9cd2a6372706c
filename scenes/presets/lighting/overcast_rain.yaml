summary: "Overcast rain: diffuse sky light only, weak contrast, distance fog (seed Fig. 3.29)"
kind: overcast_rain
sun_azimuth_deg: 135.0
sun_elevation_deg: 45.0
sun_radiance: 0.0          # overcast: no direct sun (seed 3.3.2)
sky_radiance: 0.45         # chosen
fog_density_per_m: 0.02    # chosen: visibility (3/density) about 150 m
lamp_radiance: 0.0
lamp_cone_deg: 35.0
