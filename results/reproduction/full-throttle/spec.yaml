# The trivial reference of the learning benchmark: steer 0, accelerate 1, blind to the traffic.
name: full-throttle
scenes: [A, B, C]
methods: [scripted-full-throttle]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
