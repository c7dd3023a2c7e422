# The learning benchmark (`brainsad bench learning`): does Brain-SAD learn? FULL, long-term
# only and short-term only against the scripted drivers on scenes A and B, 3 rounds (seeds) of
# 150 training episodes at the default agent sizes, then 20 evaluation episodes of the frozen
# policy. Its tables are committed under results/reproduction/.
name: learning
scenes: [A, B]
methods: [combo-01-full, combo-05-long-only, combo-08-short-only, scripted-idm, scripted-cautious]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: results/reproduction
