# FULL and the IDM driver on scene C (the learning benchmark covers A and B): does FULL use both
# policies on C? The learning benchmark's sizes.
name: full-c
scenes: [C]
methods: [combo-01-full, scripted-idm]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64}
