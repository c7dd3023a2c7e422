# Issue 9's experiment: as pcol-gate.yaml (Fear = p_col, the switch at a steady Fear of 0.1), with
# eq (2)'s imagination along the members' mean (imagination_noise false, the largest FULL gain on
# B so far: ../imagination-mean/), so Fear's p_col is read on the states the model was trained on.
name: pcol-mean
scenes: [B]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64, beta: 1.0, gate_bias_init: -3.2, imagination_noise: false}
