# Stress test (paper Table 5, Fig. 8/10): six unsignalised intersections in a row, interaction
# complexity easy - hard - easy, unevenly spaced (120-170 m, about 12-17 s of driving apart).
# The ego drives east along the main road through J1..J6; cross traffic on each side road
# grows from one light flow (J1, J6) to three flows plus a sudden crossing vehicle (J3, J4).
name: stress
description: 6 intersections in a row, complexity easy-hard-easy, uneven spacing
nodes:
  - {id: W0, x: -200, y: 0, type: dead_end}
  - {id: E0, x: 845, y: 0, type: dead_end}
  - {id: J1, x: 0, y: 0, type: priority}
  - {id: N1, x: 0, y: 100, type: dead_end}
  - {id: S1, x: 0, y: -100, type: dead_end}
  - {id: J2, x: 120, y: 0, type: priority}
  - {id: N2, x: 120, y: 100, type: dead_end}
  - {id: S2, x: 120, y: -100, type: dead_end}
  - {id: J3, x: 290, y: 0, type: right_before_left}
  - {id: N3, x: 290, y: 100, type: dead_end}
  - {id: S3, x: 290, y: -100, type: dead_end}
  - {id: J4, x: 410, y: 0, type: right_before_left}
  - {id: N4, x: 410, y: 100, type: dead_end}
  - {id: S4, x: 410, y: -100, type: dead_end}
  - {id: J5, x: 580, y: 0, type: priority}
  - {id: N5, x: 580, y: 100, type: dead_end}
  - {id: S5, x: 580, y: -100, type: dead_end}
  - {id: J6, x: 745, y: 0, type: priority}
  - {id: N6, x: 745, y: 100, type: dead_end}
  - {id: S6, x: 745, y: -100, type: dead_end}
edges:
  - {id: W02J1, from: W0, to: J1, speed: 13.89, priority: 2}
  - {id: J12J2, from: J1, to: J2, speed: 13.89, priority: 2}
  - {id: J22J3, from: J2, to: J3, speed: 13.89, priority: 2}
  - {id: J32J4, from: J3, to: J4, speed: 13.89, priority: 2}
  - {id: J42J5, from: J4, to: J5, speed: 13.89, priority: 2}
  - {id: J52J6, from: J5, to: J6, speed: 13.89, priority: 2}
  - {id: J62E0, from: J6, to: E0, speed: 13.89, priority: 2}
  - {id: N12J1, from: N1, to: J1, speed: 11.11}
  - {id: J12S1, from: J1, to: S1, speed: 11.11}
  - {id: S12J1, from: S1, to: J1, speed: 11.11}
  - {id: J12N1, from: J1, to: N1, speed: 11.11}
  - {id: N22J2, from: N2, to: J2, speed: 11.11}
  - {id: J22S2, from: J2, to: S2, speed: 11.11}
  - {id: S22J2, from: S2, to: J2, speed: 11.11}
  - {id: J22N2, from: J2, to: N2, speed: 11.11}
  - {id: N32J3, from: N3, to: J3, speed: 11.11}
  - {id: J32S3, from: J3, to: S3, speed: 11.11}
  - {id: S32J3, from: S3, to: J3, speed: 11.11}
  - {id: J32N3, from: J3, to: N3, speed: 11.11}
  - {id: N42J4, from: N4, to: J4, speed: 11.11}
  - {id: J42S4, from: J4, to: S4, speed: 11.11}
  - {id: S42J4, from: S4, to: J4, speed: 11.11}
  - {id: J42N4, from: J4, to: N4, speed: 11.11}
  - {id: N52J5, from: N5, to: J5, speed: 11.11}
  - {id: J52S5, from: J5, to: S5, speed: 11.11}
  - {id: S52J5, from: S5, to: J5, speed: 11.11}
  - {id: J52N5, from: J5, to: N5, speed: 11.11}
  - {id: N62J6, from: N6, to: J6, speed: 11.11}
  - {id: J62S6, from: J6, to: S6, speed: 11.11}
  - {id: S62J6, from: S6, to: J6, speed: 11.11}
  - {id: J62N6, from: J6, to: N6, speed: 11.11}
vtypes:
  - {id: ego, accel: 3.0, decel: 6.0, max_speed: 16.67, max_speed_lat: 1.5, sigma: 0, color: "255,0,0"}
  - {id: car, accel: 2.6, decel: 4.5, max_speed: 13.89, color: "255,255,255"}
  - {id: sudden, accel: 3.0, decel: 4.5, max_speed: 13.89, sigma: 0, color: "0,200,0", ignore_foes: true}
flows:
  - {id: j1_southbound, route: [N12J1, J12S1], vtype: car, probability: 0.2}
  - {id: j2_southbound, route: [N22J2, J22S2], vtype: car, probability: 0.35}
  - {id: j2_northbound, route: [S22J2, J22N2], vtype: car, probability: 0.35}
  - {id: j3_southbound, route: [N32J3, J32S3], vtype: car, probability: 0.5}
  - {id: j3_northbound, route: [S32J3, J32N3], vtype: car, probability: 0.5}
  - {id: j3_merge, route: [N32J3, J32J4], vtype: car, probability: 0.3}
  - {id: j4_southbound, route: [N42J4, J42S4], vtype: car, probability: 0.5}
  - {id: j4_northbound, route: [S42J4, J42N4], vtype: car, probability: 0.5}
  - {id: j4_merge, route: [N42J4, J42J5], vtype: car, probability: 0.3}
  - {id: j5_southbound, route: [N52J5, J52S5], vtype: car, probability: 0.35}
  - {id: j5_northbound, route: [S52J5, J52N5], vtype: car, probability: 0.35}
  - {id: j6_southbound, route: [N62J6, J62S6], vtype: car, probability: 0.2}
sudden:
  - {id: sudden_j3, route: [S32J3, J32N3], vtype: sudden, depart: 48, speed: 9, depart_pos: 40}
  - {id: sudden_j4, route: [N42J4, J42S4], vtype: sudden, depart: 60, speed: 9, depart_pos: 40}
ego: {route: [W02J1, J12J2, J22J3, J32J4, J42J5, J52J6, J62E0], vtype: ego, depart: 10, depart_speed: 10, depart_pos: 0}
max_steps: 3000
sensing_radius: 50
