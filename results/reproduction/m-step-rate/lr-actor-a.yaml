# Issue 9, review 18's finding 3 (F4, the M-step's rate): the long-term actor's Adam rate 1e-3
# (default 1e-4), scene A, FULL, the learning benchmark's protocol at width 256. Measured: seed 1 only.
name: lr-actor-a
scenes: [A]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 256, lr_actor: 0.001}
