# Issue 9's experiment: as pcol-gate.yaml (Fear = p_col, the switch at a steady Fear of 0.1), with
# eq (4)'s parameters kept at their start (w_gate 0, eq 20): eq (17)'s training moved pcol-gate's
# switch down to the steps' usual Fear, so the short-term share was the same in the last 3 s
# before a crash as elsewhere.
name: pcol-fixed-gate
scenes: [B]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64, beta: 1.0, gate_bias_init: -3.2, w_gate: 0.0}
