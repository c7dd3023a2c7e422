# Table 5: the 6-intersection stress test (step cap 3000 from the scene), 3 rounds of 150:
# Brain-SAD, the IDM driver, and the learning baselines FNI-RL (next to the paper's FNI-RL row)
# and SAC-Lagrangian (not in the paper), docs/baselines.md.
name: stress
scenes: [stress]
methods: [combo-01-full, scripted-idm, fni-rl, sac-lag]
rounds: 3
episodes: 150
seed: 1
