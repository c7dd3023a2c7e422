# Scenes B and C with the released sudden vehicles: SAC-Lag at baselines-small's size.
name: released-sudden-sac
scenes: [B, C]
methods: [sac-lag]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
sac-lag: {hidden: 64, batch_size: 64}
