# Combo 8: the short-term policy only (g_PFC = 0).
ablation: {gate: short_only}
