# Issue 9, review 18's finding 3 (F4): beta_KL 1 (default 10): the M-step's mean moves at about
# tau x the trust region / beta_KL per step, so 10x faster; the released scene B, FULL, the benchmark protocol at width 256.
name: kl1-b
scenes: [B]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 256, kl_weight: 1.0}
