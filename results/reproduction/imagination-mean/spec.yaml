# Issue 9's experiment: imagination along the ensemble members' mean instead of eq (2)'s samples
# (`imagination_noise: false`), FULL on scenes A and C. Scene B's runs of the same switch are in
# ../released-sudden/README.md. The learning benchmark's protocol: 3 rounds (seeds 1-3), 150
# training + 20 evaluation episodes, the agent at the quickstart's size.
name: imagination-mean
scenes: [A, C]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64, imagination_noise: false}
