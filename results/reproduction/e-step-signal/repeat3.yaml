# Issue 9, after the E-step diagnostic (q_spread ~ q_disagreement: one-step candidates' values
# differ by no more than the critics' noise): every action held for 3 simulation steps (0.3 s),
# so a candidate's braking moves the speed 3x as far and the junction is 3x fewer decisions
# away; gamma 0.99 per decision (a 30 s horizon); eq (16)'s collision label over 10 decisions
# (3 s, as the default 30 x 0.1 s). FULL, the benchmark protocol at width 256.
name: repeat3
scenes: [A, B]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
action_repeat: 3
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 256, collision_horizon: 10}
