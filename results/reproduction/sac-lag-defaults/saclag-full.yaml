# Issue 15: SAC-Lag at its default sizes (hidden 256, batch 256: SAC v2) on A and the released B,
# 3 seeds, 150 + 20 episodes.
name: saclag-full
scenes: [A, B]
methods: [sac-lag]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
