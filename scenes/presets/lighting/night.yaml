summary: "Night: no sun; combine headlights, auger light and tractor lights (seed Fig. 3.28)"
kind: night
sun_azimuth_deg: 135.0
sun_elevation_deg: -30.0   # below the horizon
sun_radiance: 0.0
sky_radiance: 0.002        # chosen: moonless sky
fog_density_per_m: 0.0
lamp_radiance: 6.0         # chosen: lamp radiance at 1 m; falls off with the square of distance
lamp_cone_deg: 35.0        # chosen half-angle
