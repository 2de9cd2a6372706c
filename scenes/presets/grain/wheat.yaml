summary: "Wheat: repose 25 deg, 772 kg/m3"
name: wheat
angle_of_repose_deg: 25.0   # US extension grain-storage tables
bulk_density_kg_m3: 772.0   # 60 lb/bu standard test weight
back_pile_lambda: 1.0       # chosen
