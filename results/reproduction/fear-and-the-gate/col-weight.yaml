# Issue 9's experiment: eq (16)'s collision weight 10 (default 1), to see whether p_col itself
# sharpens. On the default's B runs a logistic regression on the step's sector features and speed
# separates the last 3 s before a crash with AUC 0.89-0.93, the model's p_col with 0.75-0.83. The
# earlier col_weight 10 runs (B, seeds 1-2) measured Fear's AUC only, which the state deviation
# dominated.
name: col-weight
scenes: [B]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64, col_weight: 10.0}
