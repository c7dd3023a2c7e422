# Scene B (paper Fig. 5b): the ego goes straight; three flows from ahead (two straight, one
# turning left) at 0.8/s; one sudden vehicle from the west side appears at 9 m/s and turns left
# across the ego's path. The paper has it appear at 39 s; here the ego's approach releases it
# (50 m from the junction), placed to meet an ego that keeps its speed, so that it tests every
# ego, not only one holding the 10 m/s the 39 s were timed for (docs/environment.md).
name: B
description: ego straight; 3 flows from ahead at 0.8/s; sudden aside left-turner at 9 m/s, released 50 m before the junction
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
  - {id: C2S, from: C, to: S, lanes: 2, speed: 13.89, priority: 2}
  - {id: E2C, from: E, to: C, speed: 13.89}
  - {id: C2E, from: C, to: E, speed: 13.89}
  - {id: W2C, from: W, to: C, speed: 13.89}
  - {id: C2W, from: C, to: W, speed: 13.89}
vtypes:
  - {id: ego, accel: 3.0, decel: 6.0, max_speed: 16.67, max_speed_lat: 1.5, sigma: 0, color: "255,0,0"}
  - {id: car, accel: 2.6, decel: 4.5, max_speed: 13.89, color: "255,255,255"}
  - {id: sudden, accel: 3.0, decel: 4.5, max_speed: 13.89, sigma: 0, color: "0,200,0", ignore_foes: true}
flows:
  - {id: ahead_straight_1, route: [N2C, C2S], vtype: car, probability: 0.8, depart_lane: "0"}
  - {id: ahead_straight_2, route: [N2C, C2S], vtype: car, probability: 0.8, depart_lane: "1"}
  - {id: ahead_left, route: [N2C, C2E], vtype: car, probability: 0.8, depart_lane: "2"}
sudden:
  - {id: sudden_left, route: [W2C, C2N], vtype: sudden, speed: 9, release_distance: 50}
ego: {route: [S2C, C2N], vtype: ego, depart: 30, depart_speed: 10, depart_pos: 0}
max_steps: 600
sensing_radius: 50
