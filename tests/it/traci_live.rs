//! Our TraCI client against a live SUMO: one round trip per RL step, options kept across
//! reloads, SUMO's collisions quirk, a killed SUMO surfacing as a typed error, and a SUMO
//! dying with the process that started it.

use std::time::Duration;

use brainsad::env::scripted::Scripted;
use brainsad::env::{Ending, Environment};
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
    b.route_add("probe_route", &["E2C".to_string(), "C2W".to_string()]).vehicle_add(
        "probe",
        "probe_route",
        "car",
        "now",
        "5",
    );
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

/// Fifty SUMOs started at once, each on a port found by binding port 0 and releasing it (so
/// two starts can pick the same port): every start succeeds, on ports of their own, and each
/// client talks to its own SUMO: killing that SUMO, and only it, loses the connection.
#[test]
fn fifty_parallel_starts_each_reach_their_own_sumo() {
    use std::sync::{Arc, Barrier};
    const N: usize = 50;
    let s = sumo();
    let scene = brainsad::scene::prepare::prepare("A", s, &brainsad::scene::prepare::CustomEgo::default()).unwrap();
    let args = Arc::new(scene.sumo_args(0));
    let envs: Arc<Vec<(String, String)>> =
        Arc::new(s.home.iter().map(|h| ("SUMO_HOME".to_string(), h.display().to_string())).collect());
    let log_dir = tempdir("fifty-starts");
    let started = Arc::new(Barrier::new(N));
    let killed = Arc::new(Barrier::new(N));
    let handles: Vec<_> = (0..N)
        .map(|_| {
            let (args, envs, log_dir, started, killed, program) =
                (args.clone(), envs.clone(), log_dir.clone(), started.clone(), killed.clone(), s.sumo.clone());
            std::thread::spawn(move || {
                started.wait();
                let mut c =
                    traci::Client::launch_with_env(&program, &args, &log_dir, &envs).expect("every start succeeds");
                c.set_timeout(Duration::from_secs(60)).unwrap();
                c.step(0.0).unwrap();
                let (port, pid) = {
                    let p = c.process_mut().unwrap();
                    (p.port(), p.pid())
                };
                // Everyone is connected before anyone kills its SUMO.
                killed.wait();
                assert!(std::process::Command::new("kill").args(["-9", &pid.to_string()]).status().unwrap().success());
                let err = c.step(0.0).unwrap_err();
                assert!(matches!(err, TraciError::ConnectionLost { .. }), "after killing its own SUMO: {err}");
                (port, pid)
            })
        })
        .collect();
    let got: Vec<(u16, u32)> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    let ports: std::collections::HashSet<u16> = got.iter().map(|g| g.0).collect();
    let pids: std::collections::HashSet<u32> = got.iter().map(|g| g.1).collect();
    assert_eq!((ports.len(), pids.len()), (N, N), "{got:?}");
}

/// A port taken by someone else: SUMO reports the bind failure, and the start goes on on a
/// new port; a configuration SUMO refuses is returned at once with SUMO's words.
#[test]
fn a_taken_port_is_retried_and_a_bad_config_is_not() {
    let s = sumo();
    let scene = brainsad::scene::prepare::prepare("A", s, &brainsad::scene::prepare::CustomEgo::default()).unwrap();
    let envs: Vec<(String, String)> =
        s.home.iter().map(|h| ("SUMO_HOME".to_string(), h.display().to_string())).collect();
    let log_dir = tempdir("taken-port");
    let taken = std::net::TcpListener::bind(("127.0.0.1", 0)).unwrap();
    let port = taken.local_addr().unwrap().port();
    let (proc, _stream) =
        traci::SumoProcess::spawn_trying_ports(&s.sumo, &scene.sumo_args(0), &log_dir, &envs, &[port, port]).unwrap();
    assert!(proc.port() != port, "started on a free port after the bind failures");
    assert_eq!(
        traci::process::listener_of(port, std::process::id()),
        Some(traci::process::Listener::Child),
        "the taken port is still ours"
    );
    drop(proc);
    let mut bad = scene.sumo_args(0);
    bad.push("--no-such-option".into());
    let err = traci::SumoProcess::spawn_trying_ports(&s.sumo, &bad, &log_dir, &envs, &[]).unwrap_err();
    assert!(matches!(err, TraciError::Spawn { .. }) && err.to_string().contains("no-such-option"), "{err}");
}

#[test]
fn a_sumo_dies_with_the_process_that_started_it() {
    // A driver killed with SIGKILL runs no Drop. It is killed as soon as its simulating SUMO
    // (the one with --remote-port, not the `sumo --version` check before it) has exec'd, before
    // it has connected: without the parent-death signal that SUMO would wait in `accept` for
    // good (the orphan the kill-and-resume sweep test once left).
    use std::time::Instant;
    let dir = tempdir("killed-driver");
    let log = std::fs::File::create(dir.join("bench.log")).unwrap();
    let mut child = bin()
        .current_dir(&dir)
        .args(["bench", "train", "--episodes", "1", "--trace", "false", "--keep", "run", "--sumo"])
        .arg(&sumo().sumo)
        .stdout(log.try_clone().unwrap())
        .stderr(log)
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(120);
    let sumo = loop {
        if let Some(c) = children_of(child.id()).into_iter().find(|c| c.cmdline.contains("--remote-port")) {
            break c.pid;
        }
        let why = if child.try_wait().unwrap().is_some() {
            "bench train ended before it started SUMO"
        } else if Instant::now() > deadline {
            let _ = child.kill();
            "no SUMO within 120 s"
        } else {
            std::thread::sleep(Duration::from_millis(2));
            continue;
        };
        let _ = child.wait();
        panic!("{why}: {}", std::fs::read_to_string(dir.join("bench.log")).unwrap_or_default());
    };
    child.kill().unwrap(); // SIGKILL
    let _ = child.wait();
    let deadline = Instant::now() + Duration::from_secs(10);
    while running(sumo) {
        if Instant::now() > deadline {
            let _ = std::process::Command::new("kill").args(["-9", &sumo.to_string()]).status();
            panic!("SUMO {sumo} outlived the process that started it by 10 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
