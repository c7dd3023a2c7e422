# Issue 9's experiment, on scene C: every network at the default width (hidden 256; the benchmark's 64), to see
# whether the world model's collision head is limited by its size: on B its p_col separates the
# last 3 s before a crash worse than a logistic regression on the same steps in all 24 runs of
# fear-and-the-gate (AUC 0.64-0.91 against 0.84-0.93).
name: hidden-256-c
scenes: [C]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 256}
