# Scene A (paper Fig. 5a): the ego (red) turns left at an unsignalised 4-arm intersection;
# two background flows come from ahead, one straight, one turning left (probability 0.7/s each).
# The ego's road bends left as the major road (priority 3), so the oncoming flows must yield
# at the junction: the ego meets them slowing down in front of it, not a saturated stream.
name: A
description: ego turns left; 2 flows from ahead (straight, left) at 0.7/s
nodes:
  - {id: C, x: 0, y: 0, type: priority}
  - {id: N, x: 0, y: 150, type: dead_end}
  - {id: S, x: 0, y: -150, type: dead_end}
  - {id: E, x: 150, y: 0, type: dead_end}
  - {id: W, x: -150, y: 0, type: dead_end}
edges:
  - {id: S2C, from: S, to: C, speed: 13.89, priority: 3}
  - {id: C2N, from: C, to: N, speed: 13.89}
  - {id: N2C, from: N, to: C, lanes: 2, speed: 13.89}
  - {id: C2S, from: C, to: S, speed: 13.89}
  - {id: E2C, from: E, to: C, speed: 13.89}
  - {id: C2E, from: C, to: E, speed: 13.89}
  - {id: W2C, from: W, to: C, speed: 13.89}
  - {id: C2W, from: C, to: W, speed: 13.89, priority: 3}
vtypes:
  - {id: ego, accel: 3.0, decel: 6.0, max_speed: 16.67, max_speed_lat: 1.5, sigma: 0, color: "255,0,0"}
  - {id: car, accel: 2.6, decel: 4.5, max_speed: 13.89, color: "255,255,255"}
flows:
  - {id: ahead_straight, route: [N2C, C2S], vtype: car, probability: 0.7, depart_lane: "0"}
  - {id: ahead_left, route: [N2C, C2E], vtype: car, probability: 0.7, depart_lane: "1"}
ego: {route: [S2C, C2W], vtype: ego, depart: 20, depart_speed: 8, depart_pos: 20}
max_steps: 600
sensing_radius: 50
