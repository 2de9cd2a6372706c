summary: "John Deere 8R340 PST: Machine Sync plant pst1 (fitted to seed section 3.2.3)"
name: John Deere 8R340 PST
transmission: pst
machine_sync_plant: pst1         # seed section 3.2.3: PST is only practical at low sensitivity
antenna_to_cart_centre_m: 7.5    # chosen
length_m: 6.0                    # chosen
width_m: 2.6                     # chosen
height_m: 3.4                    # chosen
