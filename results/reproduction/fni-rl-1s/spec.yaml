# FNI-RL at its released code's own time step: each action held 1 s (action_repeat 10), so
# gamma 0.99 a decision looks about 100 s ahead and its H = 5 model steps 5 s, as in the code.
# Otherwise the comparison's FNI-RL (results/reproduction/comparison/spec.yaml): baselines-small's
# size, scenes B and C with the sudden vehicles released, 150 training + 20 evaluation episodes.
name: fni-rl-1s
scenes: [B, C]
methods: [fni-rl]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
action_repeat: 10
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
fni-rl: {hidden: 64, model_hidden: 64, model_fit_steps: 200, schedule: {updates_per_step: 2}}
