//! A user's own scenario (.sumocfg + the ego's id, or a route to insert it on), written by the
//! test, run through the library and through the command line.

use std::path::Path;

use brainsad::env::Ending;
use brainsad::prepare::{prepare, CustomEgo};
use brainsad::sumo_env::{EnvOptions, SumoEnv};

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
