# The comparison's FNI-RL runs on C alone (comparison/spec.yaml with its other methods and
# scene left out: the same run ids). Seeds 2-3 were run on 2026-12-22 by spec.yaml with
# `--only method=fni-rl,scene=C,round=1` (and round=2); this spec tabulated them
# (`brainsad bench learning --spec fni-C.yaml --no-run`: report-fni-rl-C/). Seed 1's run, made
# on 2026-12-21, was not on that machine.
# Issue 15: the paper's comparison (Tables 3-4, scenes B and C, the sudden vehicles released by
# the ego's approach) at the learning benchmark's sizes: Brain-SAD FULL as in
# experiments/learning.yaml (K 3, L 3, N_c 16, width 256), the scripted drivers, SAC-Lag at its
# defaults (hidden 256, batch 256) and FNI-RL at baselines-small's size (one run at its defaults
# would take several hours here). 3 rounds (seeds 1-3) of 150 training + 20 evaluation episodes.
name: comparison-bench
scenes: [C]
methods: [fni-rl]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 256}
fni-rl: {hidden: 64, model_hidden: 64, model_fit_steps: 200, schedule: {updates_per_step: 2}}
# The cautious driver times out in every episode of B (experiments/learning.yaml says why): left
# out there, as in the learning benchmark.
