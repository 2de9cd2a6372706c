summary: "Brandt 1020XR: about 1,000 bu, interior chosen (not published), flat floor"
name: Brandt 1020XR
length_m: 6.6            # chosen: interior dimensions were not found in public sources
width_m: 3.3             # chosen
depth_m: 1.7             # chosen so that the struck volume is about 1,000 bu
floor: flat
wall_thickness_m: 0.05   # chosen
floor_height_m: 0.9      # chosen
jostle_sigma_m: 0.02     # chosen
capacity_bu: 1000.0      # model designation (~1,000 bu class, REFERENCE.md)
