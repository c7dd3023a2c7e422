# Issue 9's experiment: eq (7)'s fear constraint solved at each state (`lambda_per_state: true`;
# the reading guide's default moves one lambda by dual ascent, and it never left 0 on A-C),
# FULL on A and the released B, eps_F at its default 0.2.
# The learning benchmark's protocol: 3 rounds (seeds 1-3), 150 training + 20 evaluation
# episodes, the agent at the quickstart's size.
name: lambda-per-state
scenes: [B, A]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64, lambda_per_state: true, eps_fear: 0.2}
