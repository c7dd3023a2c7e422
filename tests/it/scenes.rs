//! The built-in scenes against real SUMO: they build, load, the ego departs and meets traffic;
//! scripted policies crash or arrive where the scenes are designed to make them; rollouts are
//! deterministic per seed.

use brainsad::env::{Ending, Environment};
use brainsad::scripted::Scripted;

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
            let commanded = -(steer as f64) * lat_speed * brainsad::sumo_env::DT;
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
                assert!((m - commanded).abs() < 2e-4, "{name} steer {steer}: realised {m:.4} m, commanded {commanded:.4} m");
            }
        }
    }
}
