summary: "John Deere S660: boot 3.85 m above the cart floor, stream 1.5 m/s out and 2 m/s down, 3.8 bu/s"
name: John Deere S660
boot_height_m: 3.85          # seed section 3.1.3
exit_speed_lateral_mps: 1.5  # seed section 3.1.3
exit_speed_down_mps: 2.0     # seed section 3.1.3
max_flow_bu_s: 3.8           # seed section 3.1.3 (JD operator documentation: 3.3 or 3.8 bu/s)
auger_reach_m: 7.0           # chosen: boot to combine centre line, laterally
boot_forward_m: -1.0         # chosen: boot ahead (+) or behind (-) the GNSS antenna
length_m: 9.5                # chosen
width_m: 3.5                 # chosen
height_m: 4.0                # chosen
header_width_m: 9.1            # chosen: a 30 ft header
