# Issue 9's experiment: the gate holds the short-term policy for 2 s (20 steps) after eq (4)
# last chose it (`gate_hold_steps: 20`; eq 4 has no hold), FULL on the released scenes B and C.
# The learning benchmark's protocol: 3 rounds (seeds 1-3), 150 training + 20 evaluation
# episodes, the agent at the quickstart's size.
name: gate-hold
scenes: [C, B]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64, gate_hold_steps: 20}
