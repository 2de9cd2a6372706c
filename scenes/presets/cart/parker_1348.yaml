summary: "Parker 1348: 8.5 m x 3.5 m inside (seed 3.1.3), hopper floor, about 1,300 bu"
name: Parker 1348
length_m: 8.5            # seed section 3.1.3
width_m: 3.5             # seed section 3.1.3
depth_m: 1.85            # chosen: lowest floor point to rim; with the floor below, ~1,410 bu struck
floor:
  kind: hopper           # chosen: grain carts slope their floor toward a central trough
  side_slope_deg: 20.0   # chosen
  end_slope_deg: 0.0     # chosen
  trough_width_m: 1.5    # chosen
  trough_length_m: 0.0
wall_thickness_m: 0.05   # chosen
floor_height_m: 0.9      # chosen: lowest floor point above the ground
jostle_sigma_m: 0.02     # chosen: Gaussian sigma per sqrt(second) of unloading on the go
capacity_bu: 1300.0      # model designation (13xx = 1,300 bu class)
wheel_diameter_m: 1.9    # chosen: 900/60R32 flotation tyres are about 1.9 m
wheel_width_m: 0.75      # chosen
hitch_length_m: 2.5      # chosen: front wall to hitch eye
tarp_bows: 0             # set > 0 for a roll tarp's bows across the top
