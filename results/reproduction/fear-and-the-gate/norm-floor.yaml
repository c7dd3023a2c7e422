# Issue 9's experiment: the world model's normaliser without the inflation of the dimensions the
# warm-up saw nearly constant. It is fitted once, on the first 256 steps (less than one episode
# on B, before the ego has met a sudden vehicle), with each std floored at 0.1 in state units
# (the observation is scaled to about [-1, 1]); a sector empty during the warm-up then reads
# z = -7 when a vehicle appears. Floor 1.0: no dimension is scaled up, only centred. On the
# default's seed 1 (B) p_col's AUC for "a crash within 30 steps" over episodes 100-149 was 0.79,
# a logistic regression on the same steps' sector features and pose 0.92 (trained on episodes
# 50-99).
name: norm-floor
scenes: [B]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64, normaliser_std_floor: 1.0}
