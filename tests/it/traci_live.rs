//! Our TraCI client against a live SUMO: one round trip per RL step, options kept across
//! reloads, SUMO's collisions quirk, and a killed SUMO surfacing as a typed error.

use std::time::Duration;

use brainsad::env::{Ending, Environment};
use brainsad::scripted::Scripted;
use brainsad::Error;
use traci::ids::{DOM_SIMULATION, VAR_COLLISIONS};
use traci::{TraciError, Value};

use crate::common::*;

#[test]
fn one_round_trip_per_step_and_the_step_length_survives_reload() {
    let mut env = env("C");
    for seed in [1, 2] {
        let mut obs = env.reset(seed).unwrap();
        let mut p = idm(&env, false);
        let before = env.client_mut().round_trips;
        let mut times = Vec::new();
        for _ in 0..40 {
            let t = env.step(p.act(&obs)).unwrap();
            times.push(t.info.time);
            obs = t.obs;
        }
        assert_eq!(env.client_mut().round_trips - before, 40, "one message per step");
        // Every option is passed again on load: steps stay 0.1 s after the reload.
        for w in times.windows(2) {
            assert!((w[1] - w[0] - 0.1).abs() < 1e-6, "{w:?}");
        }
    }
}

#[test]
fn sumo_collisions_value_decodes_despite_its_item_count() {
    let mut env = env("B");
    let mut obs = env.reset(1).unwrap();
    let mut policy = Scripted::Constant([0.0, 0.0]);
    loop {
        let t = env.step(policy.act(&obs)).unwrap();
        if t.ending.is_some() {
            assert_eq!(t.ending, Some(Ending::Collision));
            break;
        }
        obs = t.obs;
    }
    // The collisions of the step just made (the ego's crash may be SUMO's or our geometric
    // one, so not necessarily listed): 1 + 9n items, whatever count SUMO declared.
    let v = env.client_mut().get(DOM_SIMULATION, VAR_COLLISIONS, "").unwrap();
    let Value::Compound(items) = v else { panic!("{v:?}") };
    let n = items[0].as_i32().unwrap() as usize;
    assert!(n >= 1);
    assert_eq!(items.len(), 1 + 9 * n);
}

#[test]
fn sumo_killed_mid_episode_is_a_typed_lost_connection() {
    let mut env = env("A");
    env.client_mut().set_timeout(Duration::from_secs(10)).unwrap();
    let mut obs = env.reset(1).unwrap();
    for _ in 0..10 {
        obs = env.step([0.0, 0.0]).unwrap().obs;
    }
    let pid = env.client_mut().process_mut().unwrap().pid();
    let status = std::process::Command::new("kill").args(["-9", &pid.to_string()]).status().unwrap();
    assert!(status.success());
    let _ = obs;
    let err = env.step([0.0, 0.0]).unwrap_err();
    // Not a timeout: the lost connection is seen at once.
    assert!(matches!(err, Error::Traci(TraciError::ConnectionLost { .. })), "{err}");
    assert!(err.to_string().contains("connection to SUMO lost"), "{err}");
}

#[test]
fn many_sumo_instances_run_side_by_side() {
    let handles: Vec<_> = (0..4)
        .map(|i| {
            std::thread::spawn(move || {
                let mut env = env("A");
                let mut obs = env.reset(i).unwrap();
                for _ in 0..20 {
                    obs = env.step([0.0, 0.0]).unwrap().obs;
                }
                obs.ego_speed
            })
        })
        .collect();
    for h in handles {
        assert!(h.join().unwrap() > 0.0);
    }
}

#[test]
fn vehicle_add_move_colour_and_remove_through_our_client() {
    use traci::ids::*;
    use traci::Batch;
    let mut env = env("A");
    env.reset(3).unwrap();
    let c = env.client_mut();
    let mut b = Batch::new();
    b.route_add("probe_route", &["E2C".to_string(), "C2W".to_string()]).vehicle_add("probe", "probe_route", "car", "now", "5");
    c.execute_ok(&b).unwrap();
    c.step(0.0).unwrap();
    let mut b = Batch::new();
    b.vehicle_set_color("probe", [0, 0, 255, 255]).vehicle_move_to_xy("probe", "E2C", 0, 100.0, -1.6, 270.0, 2);
    c.execute_ok(&b).unwrap();
    c.step(0.0).unwrap();
    assert_eq!(c.get(DOM_VEHICLE, VAR_COLOR, "probe").unwrap(), Value::Color([0, 0, 255, 255]));
    let (x, y) = c.get(DOM_VEHICLE, VAR_POSITION, "probe").unwrap().as_position().unwrap();
    assert!((x - 100.0).abs() < 1.0 && (y + 1.6).abs() < 1.0, "moved to ({x}, {y})");
    let mut b = Batch::new();
    b.vehicle_remove("probe");
    c.execute_ok(&b).unwrap();
    c.step(0.0).unwrap();
    let ids = c.get(DOM_VEHICLE, TRACI_ID_LIST, "").unwrap();
    assert!(!ids.as_string_list().unwrap().iter().any(|v| v == "probe"));
    // A refused command names itself and carries SUMO's message.
    let err = c.get(DOM_VEHICLE, VAR_SPEED, "nobody").unwrap_err();
    assert!(matches!(err, TraciError::Command { .. }) && err.to_string().contains("nobody"), "{err}");
}
