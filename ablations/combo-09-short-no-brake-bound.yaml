# Combo 9: combo 8 without b_req in the fear boundary (the box only).
ablation: {gate: short_only, projection: box_only}
