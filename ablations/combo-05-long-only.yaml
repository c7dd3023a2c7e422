# Combo 5: the long-term policy only (g_PFC = 1).
ablation: {gate: long_only}
