# Issue 9, review 18's finding 1: the benchmark's FULL seeds 1-3 on A and B again (bitwise the same
# runs), now with the E-step's signal in the step tables (q_spread, q_disagreement,
# q_accel_slope, accel_shift).
name: estep-diag
scenes: [A, B]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 256}
