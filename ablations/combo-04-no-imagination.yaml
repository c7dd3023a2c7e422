# Combo 4: no scene imagination: random policy selection, Psi = Q_cost.
ablation: {gate: random, fear_in_cost: false}
