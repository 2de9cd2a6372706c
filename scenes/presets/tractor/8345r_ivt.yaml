summary: "John Deere 8345R IVT: Machine Sync plant ivt3 (seed Eq. 3.13/3.14)"
name: John Deere 8345R IVT
transmission: ivt
machine_sync_plant: ivt3         # seed section 3.2.2, sensitivity 3
antenna_to_cart_centre_m: 7.5    # chosen: tractor antenna to the cart's floor centre, longitudinal
length_m: 6.0                    # chosen
width_m: 2.6                     # chosen
height_m: 3.4                    # chosen
