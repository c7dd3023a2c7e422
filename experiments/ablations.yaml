# Tables 1 and 2: the ten combos on scenes A and B, 3 rounds of 150 episodes of up to 600 steps.
name: ablations
scenes: [A, B]
methods:
  - combo-01-full
  - combo-02-fear-deviation-only
  - combo-03-fear-collision-only
  - combo-04-no-imagination
  - combo-05-long-only
  - combo-06-long-no-fear-cost
  - combo-07-long-no-trust-region
  - combo-08-short-only
  - combo-09-short-no-brake-bound
  - combo-10-no-fear-boundary
rounds: 3
episodes: 150
seed: 1
