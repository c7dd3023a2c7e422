//! A user's own scenario (.sumocfg + the ego's id, or a route to insert it on), written by the
//! test, run through the library and through the command line.

use std::path::Path;

use brainsad::env::sumo_env::{EnvOptions, SumoEnv};
use brainsad::env::{Ending, Environment};
use brainsad::scene::prepare::{prepare, CustomEgo};

use crate::common::*;

/// A 300 m two-edge road with a little traffic and a vehicle "me"; returns the .sumocfg.
fn write_scenario(dir: &Path) -> std::path::PathBuf {
    std::fs::write(
        dir.join("road.nod.xml"),
        r#"<nodes><node id="a" x="0" y="0" type="priority"/><node id="b" x="150" y="0" type="priority"/><node id="c" x="300" y="0" type="priority"/></nodes>"#,
    )
    .unwrap();
    std::fs::write(
        dir.join("road.edg.xml"),
        r#"<edges><edge id="ab" from="a" to="b" numLanes="1" speed="13.89"/><edge id="bc" from="b" to="c" numLanes="1" speed="13.89"/></edges>"#,
    )
    .unwrap();
    let s = sumo();
    let st = s
        .command(&s.netconvert)
        .current_dir(dir)
        .args(["-n", "road.nod.xml", "-e", "road.edg.xml", "-o", "road.net.xml", "--no-warnings", "true"])
        .status()
        .unwrap();
    assert!(st.success());
    std::fs::write(
        dir.join("road.rou.xml"),
        r#"<routes>
  <route id="r" edges="ab bc"/>
  <flow id="lead" route="r" begin="0" end="100" period="8" departSpeed="max"/>
  <vehicle id="me" route="r" depart="3" departSpeed="5"/>
</routes>"#,
    )
    .unwrap();
    let cfg = dir.join("road.sumocfg");
    std::fs::write(
        &cfg,
        r#"<configuration><input><net-file value="road.net.xml"/><route-files value="road.rou.xml"/></input></configuration>"#,
    )
    .unwrap();
    cfg
}

#[test]
fn a_custom_sumocfg_with_an_ego_id_runs() {
    let dir = tempdir("custom-id");
    let cfg = write_scenario(&dir);
    let custom = CustomEgo { id: Some("me".into()), ..CustomEgo::default() };
    let scene = prepare(cfg.to_str().unwrap(), sumo(), &custom).unwrap();
    let mut env = SumoEnv::new(sumo(), scene, EnvOptions::default()).unwrap();
    let mut p = idm(&env, false);
    let (s, _) = run(&mut env, &mut p, 1, 1);
    assert_eq!(s[0].ending, Ending::Success, "{s:?}");
    assert!(s[0].start_time >= 3.0);
}

#[test]
fn a_custom_network_with_an_inserted_ego_runs_from_the_command_line() {
    let dir = tempdir("custom-route");
    let cfg = write_scenario(&dir);
    let out = dir.join("steps.csv");
    let o = bin()
        .args(["scene", "rollout"])
        .arg(&cfg)
        .args(["--ego-route", "ab,bc", "--ego-depart", "5", "--policy", "idm", "--episodes", "1", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("1/1 episodes reached the goal"), "{stdout}");
    let csv = std::fs::read_to_string(&out).unwrap();
    assert!(csv.starts_with("episode,step,obs_0"));
    assert!(csv.lines().count() > 20);
}

#[test]
fn a_custom_scenario_without_an_ego_says_how_to_name_it() {
    let dir = tempdir("custom-noego");
    let cfg = write_scenario(&dir);
    let o = bin().args(["scene", "rollout"]).arg(&cfg).output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("road.sumocfg") && err.contains("--ego ID"), "{err}");
}

/// A third-party scenario as netedit and common tutorials write them: edge ids with '-' for
/// the reverse direction, vTypes with `laneChangeModel="LC2013"` (which SUMO refuses under
/// sublane simulation), an `unregulated` junction, XML with schema declarations. The ego
/// `Auto` (maxSpeed 12, accel 2, decel 5, maxSpeedLat 1.2) drives from the east to the west
/// across junction J1; a flow crosses from the south. Returns the .sumocfg.
fn write_third_party(dir: &Path) -> std::path::PathBuf {
    std::fs::write(
        dir.join("x.nod.xml"),
        r#"<nodes>
  <node id="J0" x="-120" y="0" type="dead_end"/><node id="J1" x="0" y="0" type="unregulated"/>
  <node id="J2" x="120" y="0" type="dead_end"/><node id="J3" x="0" y="120" type="dead_end"/>
  <node id="J4" x="0" y="-120" type="dead_end"/>
</nodes>"#,
    )
    .unwrap();
    std::fs::write(
        dir.join("x.edg.xml"),
        r#"<edges>
  <edge id="E0" from="J0" to="J1" numLanes="1" speed="13.89"/><edge id="-E0" from="J1" to="J0" numLanes="1" speed="13.89"/>
  <edge id="E1" from="J1" to="J2" numLanes="1" speed="13.89"/><edge id="-E1" from="J2" to="J1" numLanes="1" speed="13.89"/>
  <edge id="E2" from="J1" to="J3" numLanes="1" speed="13.89"/><edge id="E3" from="J4" to="J1" numLanes="1" speed="13.89"/>
</edges>"#,
    )
    .unwrap();
    let s = sumo();
    let st = s
        .command(&s.netconvert)
        .current_dir(dir)
        .args([
            "-n",
            "x.nod.xml",
            "-e",
            "x.edg.xml",
            "-o",
            "x.net.xml",
            "--no-turnarounds",
            "true",
            "--no-warnings",
            "true",
        ])
        .status()
        .unwrap();
    assert!(st.success());
    std::fs::write(
        dir.join("x.rou.xml"),
        r#"<?xml version="1.0" encoding="UTF-8"?>
<routes xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/routes_file.xsd">
    <vType id="egoType" accel="2.0" decel="5.0" maxSpeed="12" maxSpeedLat="1.2" length="4.5" laneChangeModel="LC2013" lcStrategic="1" lcLookaheadLeft="2.0" color="1,0,0"/>
    <vType id="car" accel="2.6" decel="4.5" maxSpeed="13.89" sigma="0.5" laneChangeModel="LC2013"/>
    <route id="westward" edges="-E1 -E0"/>
    <route id="northward" edges="E3 E2"/>
    <flow id="cross" type="car" route="northward" begin="0" end="200" period="9" departSpeed="max"/>
    <route id="eastward" edges="E1"/>
    <vehicle id="parked" type="car" route="eastward" depart="0" departPos="55">
        <stop lane="E1_0" endPos="60" duration="1000"/>
    </vehicle>
    <vehicle id="Auto" type="egoType" route="westward" depart="2" departPos="30" departSpeed="5"/>
    <vehicle id="Blocked" type="car" route="eastward" depart="3" departPos="58" departSpeed="0"/>
</routes>"#,
    )
    .unwrap();
    let cfg = dir.join("x.sumocfg");
    std::fs::write(
        &cfg,
        r#"<?xml version="1.0" encoding="UTF-8"?>
<configuration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/sumoConfiguration.xsd">
    <input><net-file value="x.net.xml"/><route-files value="x.rou.xml"/></input>
    <time><begin value="0"/><end value="300"/></time>
</configuration>"#,
    )
    .unwrap();
    cfg
}

#[test]
fn a_third_party_scenario_runs_as_shipped_with_its_ego_limits() {
    let dir = tempdir("third-party");
    let cfg = write_third_party(&dir);
    let custom = CustomEgo { id: Some("Auto".into()), ..CustomEgo::default() };
    let scene = prepare(cfg.to_str().unwrap(), sumo(), &custom).unwrap();
    // One notice per mended thing: the LC2013 rewrite, the unregulated junction.
    assert!(
        scene.notices.iter().any(|n| n.contains("LC2013 rewritten to SL2015") && n.contains("x.rou.xml")),
        "{:?}",
        scene.notices
    );
    assert!(scene.notices.iter().any(|n| n.contains("'unregulated' (J1)")), "{:?}", scene.notices);
    // The ego's own vType limits, not brainsad's defaults.
    assert_eq!((scene.ego_accel, scene.ego_decel, scene.ego_max_speed, scene.ego_lat_speed), (2.0, 5.0, 12.0, 1.2));
    let mut env = SumoEnv::new(sumo(), scene, EnvOptions::default()).unwrap();
    // Full throttle: the ego tops out at its own 12 m/s, not 16.67.
    let mut obs = env.reset(1).unwrap();
    assert_eq!(env.max_accel(), 2.0);
    let mut top: f64 = 0.0;
    let mut ending = None;
    for _ in 0..400 {
        let t = env.step([0.0, 1.0]).unwrap();
        top = top.max(t.info.ego.speed);
        obs = t.obs;
        if t.ending.is_some() {
            ending = t.ending;
            break;
        }
    }
    let _ = obs;
    assert!(ending.is_some(), "the episode ends");
    assert!(top > 11.9 && top <= 12.0 + 1e-6, "top speed {top}");
    // SUMO got SUMO_HOME: it validated the XML instead of warning that it could not.
    let tail = env.client_mut().process_mut().unwrap().stderr_tail();
    assert!(!tail.contains("SUMO_HOME"), "{tail}");
    // And an IDM driver reaches the goal across the unregulated junction.
    let mut p = idm(&env, true);
    let (s, _) = run(&mut env, &mut p, 1, 2);
    assert!(count(&s, Ending::Success) >= 1, "{s:?}");
}

#[test]
fn a_wrong_ego_id_fails_at_once_naming_the_ids_that_exist() {
    let dir = tempdir("third-party-wrong-ego");
    let cfg = write_third_party(&dir);
    let custom = CustomEgo { id: Some("auto".into()), ..CustomEgo::default() };
    let e = prepare(cfg.to_str().unwrap(), sumo(), &custom).unwrap_err().to_string();
    assert!(e.contains("--ego 'auto'") && e.contains("nearest ids there: Auto"), "{e}");
}

#[test]
fn an_ego_that_cannot_depart_fails_soon_after_its_depart_time() {
    // `Blocked` departs at 3 s onto the spot on E1 where `parked` stands: SUMO drops it after the
    // 1 s --max-depart-delay, and reset gives up 5 s after its depart time, not after an hour.
    let dir = tempdir("third-party-blocked");
    let cfg = write_third_party(&dir);
    let custom = CustomEgo { id: Some("Blocked".into()), ..CustomEgo::default() };
    let scene = prepare(cfg.to_str().unwrap(), sumo(), &custom).unwrap();
    let mut env = SumoEnv::new(sumo(), scene, EnvOptions::default()).unwrap();
    let e = env.reset(1).unwrap_err().to_string();
    assert!(e.contains("'Blocked' had not departed by 8.1 s"), "{e}");
    assert!(e.contains("parked") && e.contains("Auto"), "{e}");
}

#[test]
fn an_unconnected_ego_route_names_the_edges_and_hyphen_ids_are_accepted() {
    let dir = tempdir("third-party-route");
    let cfg = write_third_party(&dir);
    // `-E1` then `E2` (north) would be a left turn; `E1` does not follow `-E1` (no U-turns).
    let o = bin().args(["scene", "rollout"]).arg(&cfg).args(["--ego-route=-E1,E1"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("edges '-E1' and 'E1' do not connect") && err.contains("'-E1' leads to:"), "{err}");
    // `--ego-route -E1,-E0` (the value starts with '-') is a route, not a flag.
    let out = dir.join("steps.csv");
    let o = bin()
        .args(["scene", "rollout"])
        .arg(&cfg)
        .args(["--ego-route", "-E1,-E0", "--ego-depart", "4", "--policy", "cautious", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(stderr.contains("note:") && stderr.contains("LC2013"), "{stderr}");
    assert!(stdout.contains("episodes reached the goal"), "{stdout}");
    // The CSV's vehicle count is the scene's: the ego, `parked` and the crossing flow.
    let csv = std::fs::read_to_string(&out).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "vehicles").unwrap();
    let counts: Vec<usize> = csv.lines().skip(1).map(|l| l.split(',').nth(col).unwrap().parse().unwrap()).collect();
    // The last row may be the step the ego arrived on: SUMO has removed it (and the count reads
    // what is left within its sensing radius: nothing).
    assert!(counts[..counts.len() - 1].iter().all(|c| *c >= 2), "{counts:?}");
    assert!(counts.iter().any(|c| *c >= 3), "{counts:?}");
}
