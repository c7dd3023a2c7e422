# Issue 9's experiment: the gate on collision risk alone. Over episodes 100-149 of FULL on A and
# the released B, Fear's state-deviation half was 91-100% of Fear (91-93% on B) and carried no crash
# information on B (AUC 0.49-0.56), while p_col's AUC was 0.66-0.94 (docs/learning.md, "How much
# of Fear is risk"). Here Fear = p_col (beta 1, combo 3's Fear) and eq (4)'s bias starts where
# a steady Fear of 0.1 is the switch (g = sigmoid(W (1 - 2 f) + bias) = 0.5 at f = 0.1 with
# W 4: bias -3.2), between p_col's mean before a crash (0.12) and elsewhere (0.06).
# The learning benchmark's protocol: 3 rounds (seeds 1-3), 150 training + 20 evaluation
# episodes, the agent at the quickstart's size.
name: pcol-gate
scenes: [B, A]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64, beta: 1.0, gate_bias_init: -3.2}
