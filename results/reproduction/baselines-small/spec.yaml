# The baselines on scenes B and C (issue 15's benchmark) at a reduced size for this 2-core
# machine's budget (the defaults run about 36 ms a step here: 40-50 min per 150-episode run).
name: baselines-small
scenes: [A, B, C]
methods: [sac-lag, fni-rl]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
sac-lag: {hidden: 64, batch_size: 64}
fni-rl: {hidden: 64, model_hidden: 64, model_fit_steps: 200, schedule: {updates_per_step: 2}}
matrix:
  exclude: [{scene: A, method: fni-rl}]
