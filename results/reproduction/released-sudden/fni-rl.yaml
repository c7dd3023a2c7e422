# FNI-RL on scenes B and C with the sudden vehicles released by the ego's approach, at
# baselines-small's size (../baselines-small/spec.yaml). Measured: round 0 (seed 1) only
# (`brainsad sweep fni-rl.yaml --only round=0`); one run takes about 70 min on this machine.
name: fni-released
scenes: [B, C]
methods: [fni-rl]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
fni-rl: {hidden: 64, model_hidden: 64, model_fit_steps: 200, schedule: {updates_per_step: 2}}
