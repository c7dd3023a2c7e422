# The learning benchmark (`brainsad bench learning`): does Brain-SAD learn? FULL, long-term
# only and short-term only against the scripted drivers on scenes A and B, 3 rounds (seeds) of
# 150 training episodes, then 20 evaluation episodes of the frozen policy. Its tables are
# committed under results/reproduction/.
#
# The agent: K 3, L 3, N_c 16 (the quickstart's), every network at the tool's default width 256.
# At the full default sizes (K 5, L 5, N_c 32) one 150-episode FULL run took 18.5 min on this
# 2-core machine (issue 11), 18 learner runs about 3 h at -j 2; at these sizes a FULL run takes
# 8.3-11.8 min (2-6.5 at width 64, which this benchmark used until 2026-12-21; at 64 FULL's last-50 SR
# on the released B was 52, 48, 50 against 56, 58, 56 at 256: docs/learning.md). Delete the
# `agent` line to measure the defaults. scripted-full-throttle (steer 0, accelerate 1, blind to
# the traffic) is the trivial reference: it reaches the goal in about two thirds of the episodes
# on A and in none on B (B's sudden vehicle, released by the ego's approach, meets it every time).
name: learning
scenes: [A, B]
methods: [combo-01-full, combo-05-long-only, combo-08-short-only, scripted-idm, scripted-cautious, scripted-full-throttle]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # a scratch folder; the committed tables are copies
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 256}
# The cautious driver waits for every approaching front-half vehicle near a junction, and scene
# B's oncoming flows never leave it a gap: 10 of 10 episodes time out (600 steps each, the
# slowest runs of the benchmark); it is left out on B until it knows which vehicles cross its
# route.
matrix:
  exclude: [{scene: B, method: scripted-cautious}]
