# Issue 9's experiment: a sharper E-step. With eps_KL 0.1 the posterior weights' entropy over
# episodes 100-149 of FULL on B (pcol-gate seed 1) has a median of 2.72 against ln 16 = 2.77
# (about 15 of the 16 candidates in effect), so a step moves the long-term policy little.
# eps_KL 1.0 lets the weights concentrate on the better candidates (MPO's bound on KL(q || pi)).
name: eps-kl
scenes: [B]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64, eps_kl: 1.0}
