# Table 5: the 6-intersection stress test (step cap 3000 from the scene), 3 rounds of 150.
name: stress
scenes: [stress]
methods: [combo-01-full, scripted-idm]
rounds: 3
episodes: 150
seed: 1
