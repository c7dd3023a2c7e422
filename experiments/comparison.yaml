# Tables 3 and 4: Brain-SAD (FULL) on scenes B and C, next to our scripted drivers and the two
# learning baselines trained in this harness (docs/baselines.md): FNI-RL (the report puts it
# next to the paper's FNI-RL row) and SAC-Lagrangian (a row the paper does not have). The
# paper's other methods are shown with their published values only. 3 rounds of 150 episodes.
# The baselines' hyper-parameters are their documented defaults; a `sac-lag:` or `fni-rl:`
# block here would override them for every run of that method.
name: comparison
scenes: [B, C]
methods: [combo-01-full, scripted-idm, scripted-cautious, fni-rl, sac-lag]
rounds: 3
episodes: 150
seed: 1
