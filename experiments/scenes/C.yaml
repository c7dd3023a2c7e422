# Scene C (paper Fig. 5c): the ego goes straight; five flows from ahead (three straight at
# 0.5/s, one left at 0.7/s, one right at 0.3/s) and two sudden vehicles from the sides: one at
# 10 m/s turning right into the ego's exit, one at 8 m/s turning left across its path. The paper
# has them appear at 43 s and 45 s; here the ego's approach releases them (60 m and 45 m from
# the junction), the first placed to meet an ego that keeps its speed, the second 1 s after it
# (the paper's 2 s apart, without the two meeting each other; docs/environment.md).
name: C
description: ego straight; 5 flows from ahead; sudden aside right-turner and left-turner released by the ego's approach
nodes:
  - {id: C, x: 0, y: 0, type: priority}
  - {id: N, x: 0, y: 150, type: dead_end}
  - {id: S, x: 0, y: -150, type: dead_end}
  - {id: E, x: 150, y: 0, type: dead_end}
  - {id: W, x: -150, y: 0, type: dead_end}
edges:
  - {id: S2C, from: S, to: C, speed: 13.89, priority: 2}
  - {id: C2N, from: C, to: N, speed: 13.89, priority: 2}
  - {id: N2C, from: N, to: C, lanes: 3, speed: 13.89, priority: 2}
  - {id: C2S, from: C, to: S, lanes: 3, speed: 13.89, priority: 2}
  - {id: E2C, from: E, to: C, speed: 13.89}
  - {id: C2E, from: C, to: E, speed: 13.89}
  - {id: W2C, from: W, to: C, speed: 13.89}
  - {id: C2W, from: C, to: W, speed: 13.89}
vtypes:
  - {id: ego, accel: 3.0, decel: 6.0, max_speed: 16.67, max_speed_lat: 1.5, sigma: 0, color: "255,0,0"}
  - {id: car, accel: 2.6, decel: 4.5, max_speed: 13.89, color: "255,255,255"}
  - {id: sudden, accel: 3.0, decel: 4.5, max_speed: 13.89, sigma: 0, color: "0,200,0", ignore_foes: true}
flows:
  - {id: ahead_straight_1, route: [N2C, C2S], vtype: car, probability: 0.5, depart_lane: "0"}
  - {id: ahead_straight_2, route: [N2C, C2S], vtype: car, probability: 0.5, depart_lane: "1"}
  - {id: ahead_straight_3, route: [N2C, C2S], vtype: car, probability: 0.5, depart_lane: "1"}
  - {id: ahead_left, route: [N2C, C2E], vtype: car, probability: 0.7, depart_lane: "2"}
  - {id: ahead_right, route: [N2C, C2W], vtype: car, probability: 0.3, depart_lane: "0"}
sudden:
  - {id: sudden_right, route: [E2C, C2N], vtype: sudden, speed: 10, release_distance: 60}
  - {id: sudden_left, route: [W2C, C2N], vtype: sudden, speed: 8, release_distance: 45, meet_delay: 1}
ego: {route: [S2C, C2N], vtype: ego, depart: 33, depart_speed: 10, depart_pos: 0}
max_steps: 600
sensing_radius: 50
