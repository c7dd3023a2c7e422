//! The built-in scenes against real SUMO: they build, load, the ego departs and meets traffic;
//! scripted policies crash or arrive where the scenes are designed to make them; rollouts are
//! deterministic per seed.

use brainsad::env::scripted::Scripted;
use brainsad::env::{Ending, Environment};

use crate::common::*;

#[test]
fn every_builtin_scene_builds_loads_and_the_ego_meets_traffic() {
    for name in ["A", "B", "C", "stress"] {
        let mut env = env(name);
        let mut obs = env.reset(1).unwrap();
        let mut policy = idm(&env, false);
        let mut met = 0;
        let mut t0 = None;
        for _ in 0..300 {
            let t = env.step(policy.act(&obs)).unwrap();
            t0.get_or_insert(t.info.time);
            met += t.obs.neighbours.iter().filter(|n| n.id.is_some()).count();
            if t.ending.is_none() {
                assert!(t.info.poses.iter().any(|(id, _)| id == "ego"), "{name}: every vehicle's pose is recorded");
            }
            assert!(t.obs.state.iter().all(|v| (-1.0..=1.0).contains(v)), "{name}: state normalised");
            if t.ending.is_some() {
                break;
            }
            obs = t.obs;
        }
        assert!(met > 50, "{name}: the ego met only {met} neighbour-steps");
        assert!(t0.unwrap() > 5.0, "{name}: the episode starts at the ego's departure, not at 0");
    }
}

#[test]
fn an_aggressive_policy_collides_in_b_and_c() {
    // Never brake: hold the departure speed straight through the junction.
    for name in ["B", "C"] {
        let mut env = env(name);
        let (s, _) = run(&mut env, &mut Scripted::Constant([0.0, 0.0]), 1, 1);
        assert_eq!(s[0].ending, Ending::Collision, "{name}: {:?}", s[0]);
        assert!(s[0].total_reward < 20.0);
    }
}

#[test]
fn a_cautious_policy_reaches_the_goal_in_a() {
    let mut env = env("A");
    let mut p = idm(&env, true);
    let (s, _) = run(&mut env, &mut p, 1, 3);
    assert!(count(&s, Ending::Success) >= 2, "{s:?}");
    for e in s.iter().filter(|e| e.ending == Ending::Success) {
        // A successful episode earns the whole route's progress plus the bonus.
        assert!((e.total_reward - 100.0).abs() < 0.5, "{e:?}");
    }
}

#[test]
fn the_same_seed_gives_the_same_rollout_and_another_seed_another() {
    let mut env = env("C");
    let mut p = idm(&env, false);
    let (_, a) = run(&mut env, &mut p, 5, 1);
    let (_, b) = run(&mut env, &mut p, 5, 1);
    let (_, c) = run(&mut env, &mut p, 6, 1);
    assert!(a.lines().count() > 50);
    assert_eq!(a, b, "seed 5 twice differs");
    assert_ne!(a, c, "seeds 5 and 6 give the same rollout");
}

#[test]
fn steering_off_the_road_ends_the_episode() {
    let mut env = env("B");
    let (s, _) = run(&mut env, &mut Scripted::Constant([1.0, 0.0]), 1, 1);
    assert_eq!(s[0].ending, Ending::OffRoad, "{:?}", s[0]);
    assert!(s[0].steps < 60, "{:?}", s[0]);
}

#[test]
fn the_stress_test_crosses_six_intersections_past_the_600_step_cap() {
    let mut env = env("stress");
    assert!(env.max_steps() > 600);
    let mut p = idm(&env, false);
    let (s, _) = run(&mut env, &mut p, 1, 1);
    assert_eq!(s[0].ending, Ending::Success, "{:?}", s[0]);
    assert!(s[0].steps > 600, "{:?}", s[0]);
}

/// Steering: every step's realised sideways move (the change of the ego's lateral offset)
/// is the documented `-steer * maxSpeedLat * 0.1 s`, for small, medium and full steers in
/// both directions (SUMO's own lateral dynamics used to realise a third to two thirds of it).
#[test]
fn the_realised_lateral_move_per_step_is_the_commanded_one() {
    for name in ["B", "C"] {
        let mut env = env(name);
        env.reset(1).unwrap();
        let lat_speed = env.scene().ego_lat_speed;
        let mut prev = env.step([0.0, 0.0]).unwrap().info.lateral_offset;
        for (steer, steps) in [(0.1f32, 5), (-0.1, 5), (0.5, 3), (-0.5, 3), (1.0, 4), (-1.0, 4)] {
            let commanded = -(steer as f64) * lat_speed * brainsad::env::sumo_env::DT;
            let mut moves = Vec::new();
            for _ in 0..steps {
                let t = env.step([steer, 0.0]).unwrap();
                assert!(t.ending.is_none() && !t.info.refused.iter().any(|r| r.contains("0x15")), "{name}: {t:?}");
                assert!(!t.obs.in_junction, "{name}: the measurement stays on the approach lane");
                moves.push(t.info.lateral_offset - prev);
                prev = t.info.lateral_offset;
            }
            eprintln!("scene {name} steer {steer:+.1}: commanded {commanded:+.4} m/step, realised {moves:.4?}");
            for m in &moves {
                assert!(
                    (m - commanded).abs() < 2e-4,
                    "{name} steer {steer}: realised {m:.4} m, commanded {commanded:.4} m"
                );
            }
        }
    }
}

/// Scene B's junction, as netconvert builds it: oncoming straight-through cars cross on the
/// diagonal internal lanes `:C_1_0`/`:C_1_1`, pointing up to 21 degrees off south. Moved on
/// along their lanes they pass the ego; moved on straight along their heading (the old
/// prediction) they ran into its lane.
#[test]
fn the_predicted_ttc_follows_the_lanes_through_scene_b_junction() {
    use brainsad::env::geometry::Pose;
    use brainsad::env::observation::{predicted_ttc, Track, TtcPredictor};
    let env = env("B");
    let net = env.network();
    // The ego: front 7 m before the junction on S2C_0 (x = 1.6, north) at 10 m/s.
    let s2c = net.lane("S2C_0").unwrap();
    let (ego_front, ego_len) = (s2c.length - 7.0, 5.0);
    let ego = Pose {
        x: 1.6,
        y: s2c.shape[1].1 - 7.0 - 0.5 * ego_len,
        heading: std::f64::consts::FRAC_PI_2,
        length: ego_len,
        width: 1.8,
        speed: 10.0,
    };
    let route = ["C2N".to_string()];
    let predictor = TtcPredictor::new(Track::along(&ego, &net.path_ahead("S2C_0", ego_front, Some(&route), 100.0)));
    // The oncoming car: front 6 m into :C_1_1 (its steepest part), heading along the lane.
    let lane = net.lane(":C_1_1").unwrap();
    let ahead = net.path_ahead(":C_1_1", 6.0, None, 100.0);
    assert!(ahead.last().unwrap().0 == -1.6, "the lane leads onto C2S_1: {ahead:?}");
    let (front, next) = (ahead[0], ahead[1]);
    let heading = (next.1 - front.1).atan2(next.0 - front.0);
    let off_south = (heading + std::f64::consts::FRAC_PI_2).to_degrees();
    assert!(off_south > 10.0, "{} points {off_south:.1} deg off south", lane.id);
    let other = Pose {
        x: front.0 - 2.5 * heading.cos(),
        y: front.1 - 2.5 * heading.sin(),
        heading,
        length: 5.0,
        width: 1.8,
        speed: 10.0,
    };
    let straight = predicted_ttc(&ego, &other);
    let along = predictor.ttc(&Track::along(&other, &ahead));
    eprintln!("oncoming car on {}: straight-line TTC {straight:.2} s, along its lane {along}", lane.id);
    assert!(straight < 3.0, "the straight-line prediction saw a conflict: {straight}");
    assert!(along.is_infinite(), "along its lane it passes: {along}");
}

/// Live in scene B with the IDM driver: no oncoming straight-through car (on `:C_1_*`, or
/// still on N2C bound for C2S) ever has a finite predicted TTC, while the old straight-line
/// prediction gave many of them one.
#[test]
fn oncoming_straight_through_cars_are_no_conflict_in_scene_b() {
    use brainsad::env::observation::predicted_ttc;
    use traci::ids::{DOM_VEHICLE, VAR_LANE_ID};
    let mut env = env("B");
    let (mut seen_in_junction, mut straight_finite) = (0, 0);
    for seed in [1, 2] {
        let mut obs = env.reset(seed).unwrap();
        let mut p = idm(&env, false);
        loop {
            let t = env.step(p.act(&obs)).unwrap();
            if t.ending.is_some() {
                break;
            }
            let ttcs = env.vehicle_ttcs().to_vec();
            for (id, ttc) in ttcs {
                if !id.starts_with("ahead_straight") {
                    continue;
                }
                let lane = env.client_mut().get(DOM_VEHICLE, VAR_LANE_ID, &id).unwrap();
                let lane = lane.as_str().unwrap_or_default().to_string();
                let pose = t.info.poses.iter().find(|(v, _)| *v == id).unwrap().1;
                if lane.starts_with(":C_1_") {
                    seen_in_junction += 1;
                    if predicted_ttc(&t.info.ego, &pose) < 3.0 {
                        straight_finite += 1;
                    }
                }
                assert!(
                    ttc.is_infinite(),
                    "seed {seed}, {:.1} s: oncoming {id} on {lane} has predicted TTC {ttc}",
                    t.info.time
                );
            }
            obs = t.obs;
        }
    }
    eprintln!("oncoming straight-through car-steps inside the junction: {seen_in_junction}, straight-line TTC < 3 s in {straight_finite}");
    assert!(seen_in_junction > 10, "the test saw only {seen_in_junction} junction crossings");
}

/// Scene A's left turn runs two internal lanes (`:C_8_0` 3.71 m, `:C_13_0` 13.14 m): the route
/// is 142.80 + 3.71 + 13.14 + 139.60 = 299.25 m, less the ego's 20 m depart position.
#[test]
fn scene_a_route_length_counts_both_internal_lanes_of_the_left_turn() {
    let mut env = env("A");
    let full = env.network().route_length(&["S2C".into(), "C2W".into()]).unwrap();
    assert!((full - 299.25).abs() < 1e-6, "{full}");
    env.reset(1).unwrap();
    let t = env.step([0.0, 0.0]).unwrap();
    eprintln!("scene A: route {full:.2} m, {:.2} m to drive from the ego's departure", t.info.route_length);
    assert!((t.info.route_length - 279.25).abs() < 1e-6, "{}", t.info.route_length);
}

#[test]
fn released_sudden_vehicles_meet_a_full_throttle_ego_and_let_a_yielding_one_pass() {
    // Before the release (the sudden vehicles departing on the clock), a full-throttle ego was
    // through B's and C's junction before they came: 20 of 20 successes on B, 19 of 20 on C.
    for (name, first) in [("B", "sudden_left"), ("C", "sudden_right")] {
        let mut env = env(name);
        let mut obs = env.reset(1).unwrap();
        let mut policy = Scripted::Constant([0.0, 1.0]);
        let (mut released_at, mut ending, mut near_at_end) = (None, None, f64::INFINITY);
        for _ in 0..600 {
            let t = env.step(policy.act(&obs)).unwrap();
            let ego = t.info.ego;
            if released_at.is_none() && t.info.poses.iter().any(|(id, _)| id == first) {
                // Released within its distance (50 m on B, 60 m on C) of the meeting point just
                // before the junction (the node at (0, 0)): the ego is 40-75 m from the node.
                released_at = Some(ego.x.hypot(ego.y));
            }
            if t.ending.is_some() {
                ending = t.ending;
                near_at_end = t
                    .info
                    .poses
                    .iter()
                    .filter(|(id, _)| id.starts_with("sudden"))
                    .map(|(_, p)| (p.x - ego.x).hypot(p.y - ego.y))
                    .fold(f64::INFINITY, f64::min);
                break;
            }
            obs = t.obs;
        }
        let d = released_at.unwrap_or_else(|| panic!("{name}: '{first}' never appeared"));
        assert!((35.0..80.0).contains(&d), "{name}: released with the ego {d:.1} m from the junction");
        assert_eq!(ending, Some(Ending::Collision), "{name}");
        assert!(near_at_end < 8.0, "{name}: the collision is with a sudden vehicle ({near_at_end:.1} m away)");
    }
    // The IDM driver yields to a short predicted TTC: it lets B's vehicle pass.
    let mut env = env("B");
    let mut p = idm(&env, false);
    let (s, _) = run(&mut env, &mut p, 1, 3);
    assert!(count(&s, Ending::Success) >= 2, "{s:?}");
}

#[test]
fn an_action_repeated_three_times_is_three_steps_of_it() {
    // Scene A, seed 3: one environment of 0.1 s steps, one holding each action for 3 of them
    // (the spec's `action_repeat: 3`). Ten held actions (accelerate, then brake, with a small
    // steer) are thirty single steps: the same pose, speed and time, the sums of the rewards
    // and costs, and a 0.3 s step; the cap counts simulation steps (600 -> 200 steps).
    let s = sumo();
    let scene = || brainsad::scene::prepare::prepare("A", s, &brainsad::scene::prepare::CustomEgo::default()).unwrap();
    let opts = |k| brainsad::env::sumo_env::EnvOptions { action_repeat: k, ..Default::default() };
    let mut one = brainsad::env::sumo_env::SumoEnv::new(s, scene(), opts(1)).unwrap();
    let mut three = brainsad::env::sumo_env::SumoEnv::new(s, scene(), opts(3)).unwrap();
    assert!(one.step_length() == 0.1 && (three.step_length() - 0.3).abs() < 1e-12);
    assert_eq!((one.max_steps(), three.max_steps()), (600, 200));
    one.reset(3).unwrap();
    three.reset(3).unwrap();
    for i in 0..10 {
        let a = if i < 6 { [0.1, 1.0] } else { [-0.1, -0.5] };
        let (mut reward, mut cost, mut progress) = (0.0, 0.0, 0.0);
        let mut last = None;
        for _ in 0..3 {
            let t = one.step(a).unwrap();
            (reward, cost, progress) = (reward + t.reward, cost + t.cost, progress + t.info.progress);
            last = Some(t);
        }
        let (a1, a3) = (last.unwrap(), three.step(a).unwrap());
        assert!(a1.ending.is_none() && a3.ending.is_none(), "step {i}");
        assert!((a1.info.time - a3.info.time).abs() < 1e-9, "step {i}: {} vs {}", a1.info.time, a3.info.time);
        let (p1, p3) = (&a1.info.ego, &a3.info.ego);
        assert!((p1.x - p3.x).abs() < 1e-6 && (p1.y - p3.y).abs() < 1e-6, "step {i}: {p1:?} vs {p3:?}");
        assert!((p1.speed - p3.speed).abs() < 1e-9, "step {i}");
        assert!((reward - a3.reward).abs() < 1e-9 && (cost - a3.cost).abs() < 1e-9, "step {i}");
        assert!((progress - a3.info.progress).abs() < 1e-9, "step {i}");
        assert_eq!(a1.obs.state, a3.obs.state, "step {i}");
    }
}
