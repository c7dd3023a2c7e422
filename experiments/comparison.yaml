# Tables 3 and 4: Brain-SAD (FULL) on scenes B and C, next to our scripted drivers (the paper's
# other methods are shown with their published values only), 3 rounds of 150 episodes.
name: comparison
scenes: [B, C]
methods: [combo-01-full, scripted-idm, scripted-cautious]
rounds: 3
episodes: 150
seed: 1
