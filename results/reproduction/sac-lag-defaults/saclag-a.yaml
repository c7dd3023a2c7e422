# Issue 15: SAC-Lag's 3 seeds on scene A again (A is unchanged since baselines-small, whose
# runs went with an earlier machine), at baselines-small's reduced size.
name: saclag-a
scenes: [A]
methods: [sac-lag]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
sac-lag: {hidden: 64, batch_size: 64}
