# Issue 9, review 18's finding 2: eta per E-step state (eta_per_state: true), so the speed
# states' weights get the trust region's KL too; FULL, the benchmark protocol at width 256.
# Each state's fit starts at its small-KL solution (eta-state.yaml's started every buffer
# state at the current state's eta, and 5 Newton steps left some short of their solution).
name: eta-state2
scenes: [A, B]
methods: [combo-01-full]
rounds: 3
episodes: 150
eval_episodes: 20
seed: 1
output: runs  # beside this file (git-ignored); the measured runs were written to a scratch folder
agent: {ensemble_size: 3, horizon: 3, candidates: 16, hidden: 256, eta_per_state: true}
