# Scenes B and C with the sudden vehicles released by the ego's approach (commit 8ee61e8):
# the learning benchmark's learners and scripted drivers (SAC-Lag: sac-lag.yaml).
# The learning benchmark's protocol: 3 rounds (seeds 1-3), 150 training + 20 evaluation
# episodes, the agent at the quickstart's size.
name: released-sudden
scenes: [B, C]
methods: [combo-01-full, combo-05-long-only, combo-08-short-only, scripted-idm, scripted-cautious, scripted-full-throttle]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64}
matrix:
  exclude: [{scene: B, method: scripted-cautious}, {scene: C, method: combo-05-long-only}, {scene: C, method: combo-08-short-only}]
