//! The command line: output snapshots and the error messages of bad input.

use crate::common::*;

fn run_cli(args: &[&str]) -> (i32, String, String) {
    let o = bin().args(args).output().unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

#[test]
fn scene_list_snapshot() {
    let (code, out, _) = run_cli(&["scene", "list"]);
    assert_eq!(code, 0);
    let expected = "\
A          600 steps  ego turns left; 2 flows from ahead (straight, left) at 0.7/s
B          600 steps  ego straight; 3 flows from ahead at 0.8/s; sudden aside left-turner at 9 m/s, released 50 m before the junction
C          600 steps  ego straight; 5 flows from ahead; sudden aside right-turner and left-turner released by the ego's approach
stress    3000 steps  6 intersections in a row, complexity easy-hard-easy, uneven spacing
";
    assert_eq!(out, expected);
}

#[test]
fn doctor_names_sumo_and_the_caches() {
    let (code, out, err) = run_cli(&["doctor"]);
    assert_eq!(code, 0, "{err}");
    for key in ["sumo:", "netconvert:", "version:    Eclipse SUMO sumo", "found via:", "cache:", "scenes:"] {
        assert!(out.contains(key), "missing {key} in\n{out}");
    }
}

#[test]
fn an_unknown_scene_lists_the_valid_ones() {
    let (code, _, err) = run_cli(&["scene", "rollout", "Z"]);
    assert_eq!(code, 2, "a usage error");
    assert!(err.contains("unknown scene 'Z'") && err.contains("\"stress\""), "{err}");
}

#[test]
fn a_bad_action_names_the_flag_and_the_form() {
    let (code, _, err) = run_cli(&["scene", "rollout", "A", "--policy", "constant", "--action", "2,0"]);
    assert_eq!(code, 2, "a usage error");
    assert!(err.contains("--action '2,0'") && err.contains("steer,accel"), "{err}");
}

#[test]
fn a_missing_sumo_path_names_the_flag() {
    let (code, _, err) = run_cli(&["--sumo", "/nonexistent/sumo", "doctor"]);
    assert_eq!(code, 1);
    assert!(err.contains("--sumo /nonexistent/sumo") && err.contains("bin/sumo"), "{err}");
}

#[test]
fn a_bad_scene_file_names_the_file_line_and_key() {
    let dir = tempdir("badscene");
    let text = brainsad::scene::BUILTIN[0].1.replace("sensing_radius: 50", "sensing_radius: 50\nspeed_limit: 3");
    let path = dir.join("bad.yaml");
    std::fs::write(&path, text).unwrap();
    let (code, _, err) = run_cli(&["scene", "build", path.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("bad.yaml") && err.contains("line") && err.contains("speed_limit"), "{err}");
}

#[test]
fn scene_build_prints_where_the_files_are() {
    let (code, out, err) = run_cli(&["scene", "build", "B"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("scene B built in") && out.contains("scene.net.xml") && out.contains("scene.sumocfg"),
        "{out}"
    );
}

#[test]
fn plan_into_a_closed_pipe_exits_quietly() {
    // `brainsad plan ... | head`: the reader is gone before plan writes its lines.
    let spec = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/paper.yaml");
    let dir = tempdir("closed-pipe");
    let mut child = bin()
        .current_dir(&dir)
        .arg("plan")
        .arg(&spec)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(err.is_empty(), "{err}");
}
