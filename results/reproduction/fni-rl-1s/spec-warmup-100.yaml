# The same as spec.yaml with FNI-RL's warm-up at 100 decisions (the code's 1000 at 1 s
# decisions is more than spec.yaml's runs store in 150 episodes), seed 1 only.
name: fni-rl-1s-policy
scenes: [B, C]
methods: [fni-rl]
rounds: 1
episodes: 150
eval_episodes: 20
seed: 1
action_repeat: 10
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
fni-rl: {hidden: 64, model_hidden: 64, model_fit_steps: 200, schedule: {warmup_steps: 100, random_warmup: false, updates_per_step: 2}}
