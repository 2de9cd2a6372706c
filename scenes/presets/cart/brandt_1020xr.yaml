summary: "Brandt 1020XR: about 1,000 bu, interior chosen (not published), flat floor"
name: Brandt 1020XR
length_m: 6.6            # chosen: interior dimensions were not found in public sources
width_m: 3.3             # chosen
depth_m: 1.7             # chosen so that the struck volume is about 1,000 bu
floor: flat
wall_thickness_m: 0.05   # chosen
floor_height_m: 0.9      # chosen
jostle_sigma_m: 0.02     # chosen
capacity_bu: 1000.0      # model designation (the 1020XR is a ~1,000 bu cart)
wheel_diameter_m: 1.9    # chosen: 900/60R32 flotation tyres are about 1.9 m
wheel_width_m: 0.75      # chosen
hitch_length_m: 2.5      # chosen: front wall to hitch eye
tarp_bows: 0             # set > 0 for a roll tarp's bows across the top
