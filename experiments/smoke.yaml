# What the tests run: every part of a sweep in seconds (two rounds so the report has a std).
name: smoke
scenes: [A]
methods: [combo-01-full, scripted-idm]
rounds: 2
episodes: 2
max_steps: 80
eval_episodes: 2
seed: 7
agent: {ensemble_size: 2, horizon: 2, candidates: 8, hidden: 32, warmup_steps: 40, batch_size: 16}
