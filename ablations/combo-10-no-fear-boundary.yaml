# Combo 10: combo 8 without any fear boundary (the raw action, clamped by physical limits).
ablation: {gate: short_only, projection: none}
