summary: "John Deere S790: as the S660 stream (seed gives the same), longer auger"
name: John Deere S790
boot_height_m: 3.85          # seed section 3.1.3 gives it for the S660; taken the same here
exit_speed_lateral_mps: 1.5  # seed
exit_speed_down_mps: 2.0     # seed
max_flow_bu_s: 3.8           # seed
auger_reach_m: 7.6           # chosen: the S790 offers a longer auger
boot_forward_m: -1.0         # chosen
length_m: 10.0               # chosen
width_m: 3.6                 # chosen
height_m: 4.1                # chosen
header_width_m: 9.1            # chosen: a 30 ft header
