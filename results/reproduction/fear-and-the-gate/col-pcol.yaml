# Issue 9's experiment: the gate on a sharper p_col. Eq (16)'s collision weight 10 (p_col's mean in
# the last 3 s before a crash rose from 0.12 to 0.26 on B seed 1, col-weight.yaml), Fear = p_col
# (beta 1) and eq (4)'s bias starting where a steady Fear of 0.15 is the switch
# (bias = -W (1 - 2 f) = -4 x 0.7 = -2.8).
name: col-pcol
scenes: [B]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64, col_weight: 10.0, beta: 1.0, gate_bias_init: -2.8}
