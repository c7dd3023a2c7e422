# Combo 6: combo 5 without the dynamic fear cost (lambda = 0).
ablation: {gate: long_only, fear_cost_multiplier: false}
