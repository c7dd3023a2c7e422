//! Rerun recordings: written by a run, read back through the rerun crates, holding the entity
//! paths and timelines the docs list with the right number of rows.

use std::path::Path;

use crate::common::*;

#[test]
fn a_run_writes_a_recording_that_reads_back() {
    let dir = tempdir("trace");
    let spec = dir.join("spec.yaml");
    std::fs::write(
        &spec,
        "name: t\nscenes: [B]\nmethods: [combo-01-full, scripted-idm]\nepisodes: 3\nmax_steps: 60\nseed: 3\n\
         agent: {ensemble_size: 2, horizon: 2, candidates: 8, hidden: 32, warmup_steps: 20, batch_size: 16, offline_every: 5}\n\
         trace: {every: 2, max_collisions: 0}\n",
    )
    .unwrap();
    let o = bin().current_dir(&dir).args(["sweep", spec.to_str().unwrap(), "-j", "1"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let runs = brainsad::run::find_runs(&dir.join("results/t"));
    let agent_run = runs.iter().find(|d| d.to_string_lossy().contains("combo-01-full")).unwrap();
    let rrd = agent_run.join("trace.rrd");
    let s = brainsad::trace::summarize(&rrd).unwrap();
    // Episodes 0 and 2 are recorded (the first, every 2nd, the last); 1 is not.
    let (steps, episodes) = brainsad::tables::read_run(agent_run).unwrap();
    let _ = steps;
    let ca = episodes.column("steps").unwrap().u32().unwrap().clone();
    let per_episode: Vec<u32> = (0..ca.len()).map(|i| ca.get(i).unwrap()).collect();
    let recorded_steps = (per_episode[0] + per_episode[2]) as usize;
    for entity in [
        "/signals/fear",
        "/signals/ne",
        "/signals/serotonin",
        "/signals/gate",
        "/signals/policy",
        "/signals/lambda",
        "/signals/eta",
        "/reward/step",
        "/reward/cumulative",
        "/cost/step",
        "/ego/speed",
        "/ego/speed_limit",
        "/ego/min_ttc",
        "/actions/executed/steer",
        "/actions/executed/accel",
        "/scene/vehicles",
    ] {
        let e = s.get(entity).unwrap_or_else(|| panic!("no {entity} in {:?}", s.keys().collect::<Vec<_>>()));
        assert_eq!(e.rows, recorded_steps, "{entity}");
        for t in ["episode", "step", "sim_time"] {
            assert!(e.timelines.contains(t), "{entity} lacks timeline {t}: {:?}", e.timelines);
        }
    }
    let path_rows = per_episode[0] / 10 + 1 + per_episode[2] / 10 + 1;
    assert!(s["/scene/ego_path"].rows as u32 >= path_rows - 2 && s["/scene/ego_path"].rows as u32 <= path_rows, "{:?}", s["/scene/ego_path"]);
    assert!(s["/scene/road"].is_static && s["/scene/road"].static_rows >= 1 && s["/scene/road"].rows == 0);
    assert!(s.get("/events").is_some_and(|e| e.rows >= 2), "episode endings are events");
    assert!(s.keys().any(|k| k.starts_with("/losses/")), "offline losses are logged");
    // The scripted run records the scene and the ego but no agent signals.
    let scripted = runs.iter().find(|d| d.to_string_lossy().contains("scripted-idm")).unwrap();
    let s2 = brainsad::trace::summarize(&scripted.join("trace.rrd")).unwrap();
    assert!(s2["/ego/speed"].rows > 0);
    assert!(s2.get("/signals/fear").is_none_or(|e| e.rows == 0), "a scripted run has no fear");
    // `brainsad view --print` lists them; without a viewer, `view` says how to install one.
    let o = bin().args(["view", "--print"]).arg(agent_run).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && out.contains("/signals/fear") && out.contains("sim_time"), "{out}");
    if which_rerun().is_none() {
        let o = bin().env("BRAINSAD_CACHE", dir.join("no-cache")).args(["view"]).arg(&rrd).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1));
        assert!(err.contains("pip install rerun-sdk==0.36.3"), "{err}");
    }
}

fn which_rerun() -> Option<std::path::PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).map(|d| d.join("rerun")).find(|p| Path::new(p).is_file())
}
