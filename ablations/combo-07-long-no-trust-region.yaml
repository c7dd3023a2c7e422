# Combo 7: combo 6 without the KL trust region (fixed eta, no KL term).
ablation: {gate: long_only, fear_cost_multiplier: false, trust_region: false}
