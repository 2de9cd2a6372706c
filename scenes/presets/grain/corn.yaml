summary: "Shelled corn: repose 23 deg, 721 kg/m3"
name: shelled corn
angle_of_repose_deg: 23.0   # seed section 3.1.3; US extension grain-storage tables
bulk_density_kg_m3: 721.0   # 56 lb/bu standard test weight: 25.40 kg per 0.0352391 m³
back_pile_lambda: 1.0       # chosen: no back-pile reduction unless a scenario asks
