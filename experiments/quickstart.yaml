# The quickstart: a few minutes on 2 cores. Scene A, Brain-SAD FULL and the short-term-only
# ablation, one round of 40 episodes with a small agent.
name: quickstart
scenes: [A]
methods: [combo-01-full, combo-08-short-only]
rounds: 1
episodes: 40
eval_episodes: 10

seed: 1
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 64, warmup_steps: 128, batch_size: 32}
