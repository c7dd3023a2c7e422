//! Rerun recordings: written by a run (one recording per recorded episode, named, with the
//! run's properties and a default blueprint), read back through the rerun crates; and rendered
//! by the real viewer (rerun-sdk 0.36.3) under Xvfb to a PNG that must show the scene.

use std::path::{Path, PathBuf};

use crate::common::*;

/// A small sweep of `methods` on scene B; returns the run directories.
fn smoke_runs(name: &str, methods: &str) -> Vec<PathBuf> {
    let dir = tempdir(name);
    let spec = dir.join("spec.yaml");
    std::fs::write(
        &spec,
        format!(
            "name: t\nscenes: [B]\nmethods: [{methods}]\nepisodes: 3\nmax_steps: 60\nseed: 3\n\
             agent: {{ensemble_size: 2, horizon: 2, candidates: 8, hidden: 32, warmup_steps: 20, batch_size: 16, offline_every: 5}}\n\
             trace: {{every: 2, max_collisions: 0}}\n"
        ),
    )
    .unwrap();
    let o = bin().current_dir(&dir).args(["sweep", spec.to_str().unwrap(), "-j", "1"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    brainsad::experiment::run::find_runs(&dir.join("results/t"))
}

#[test]
fn a_run_writes_one_named_recording_per_recorded_episode() {
    let runs = smoke_runs("trace", "combo-01-full, scripted-idm");
    let agent_run = runs.iter().find(|d| d.to_string_lossy().contains("combo-01-full")).unwrap();
    let rrd = agent_run.join("trace.rrd");
    let (_, episodes) = brainsad::experiment::tables::read_run(agent_run).unwrap();
    let ca = episodes.column("steps").unwrap().u32().unwrap().clone();
    let per_episode: Vec<u32> = (0..ca.len()).map(|i| ca.get(i).unwrap()).collect();
    let endings = episodes.column("ending").unwrap().str().unwrap().clone();
    // Episodes 0 and 2 are recorded (the first, every 2nd, the last); 1 is not. Each is a
    // recording of its own, named after the run, the episode and its ending.
    let recs = brainsad::experiment::trace::recordings(&rrd).unwrap();
    assert_eq!(recs.len(), 2, "{:?}", recs.iter().map(|r| &r.name).collect::<Vec<_>>());
    for (r, ep) in recs.iter().zip([0usize, 2]) {
        assert_eq!(r.name, format!("B · combo-01-full · r0 · ep {ep} · {}", endings.get(ep).unwrap()));
        assert_eq!(r.properties["brainsad/scene"], "B");
        assert_eq!(r.properties["brainsad/method"], "combo-01-full");
        assert_eq!(r.properties["brainsad/seed"], "3");
        assert_eq!(r.properties["brainsad/spec"], "t");
        assert!(!r.properties["brainsad/commit"].is_empty());
        assert!(r.properties["brainsad/config"].contains("ensemble_size: 2"), "the resolved config");
        assert_eq!(r.properties["episode/episode"], ep.to_string());
        assert_eq!(r.properties["episode/steps"], per_episode[ep].to_string());
        let steps = per_episode[ep] as usize;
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
            "/cost/cumulative",
            "/ego/speed",
            "/ego/speed_limit",
            "/ego/min_ttc",
            "/actions/executed/steer",
            "/actions/executed/accel",
            "/scene/vehicles",
        ] {
            let e = r
                .entities
                .get(entity)
                .unwrap_or_else(|| panic!("no {entity} in {:?}", r.entities.keys().collect::<Vec<_>>()));
            assert_eq!(e.rows, steps, "{entity} of episode {ep}");
            for t in ["step", "sim_time", "run_step"] {
                assert!(e.timelines.contains(t), "{entity} lacks timeline {t}: {:?}", e.timelines);
            }
            assert!(!e.timelines.contains("episode"), "a file's recording is one episode: no episode timeline");
        }
        // The series carry their names; the threshold line is two points; one ending event.
        assert!(r.entities["/signals/gate"].static_rows == 1);
        assert_eq!(r.entities["/signals/gate_threshold"].rows, 2);
        assert_eq!(r.entities["/events/ending"].rows, 1);
        let path_rows = (per_episode[ep] / 10 + 1) as usize;
        assert!(
            (path_rows - 1..=path_rows).contains(&r.entities["/scene/ego_path"].rows),
            "{:?}",
            r.entities["/scene/ego_path"]
        );
        assert!(r.entities["/scene/road"].is_static && r.entities["/scene/road"].rows == 0);
        // An episode that never switched says so; one that did has as many switch events.
        let switches: usize = r.properties["episode/policy_switches"].parse().unwrap();
        match switches {
            0 => assert_eq!(r.entities.get("/events/note").map(|e| e.rows), Some(1)),
            n => assert_eq!(r.entities["/events/policy_switch"].rows, n),
        }
    }
    assert!(recs.iter().any(|r| r.entities.keys().any(|k| k.starts_with("/losses/"))), "offline losses are logged");
    // The default blueprint came along, with the scene view's bounds.
    let bp = brainsad::experiment::trace::blueprint_paths(&rrd).unwrap();
    assert!(bp.contains("/viewport") && bp.iter().any(|p| p.ends_with("/VisualBounds2D")), "{bp:?}");
    // The scripted run records the scene and the ego but no agent signals.
    let scripted = runs.iter().find(|d| d.to_string_lossy().contains("scripted-idm")).unwrap();
    let s2 = brainsad::experiment::trace::summarize(&scripted.join("trace.rrd")).unwrap();
    assert!(s2["/ego/speed"].rows > 0);
    assert!(s2.get("/signals/fear").is_none_or(|e| e.rows == 0), "a scripted run has no fear");
    // `brainsad view --print` lists them; without a viewer, `view` says how to install one.
    let o = bin().args(["view", "--print"]).arg(agent_run).output().unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success()
            && out.contains("/signals/fear")
            && out.contains("recording \"B · combo-01-full · r0 · ep 2"),
        "{out}"
    );
    let empty = tempdir("trace-empty");
    let o = bin()
        .env("BRAINSAD_CACHE", empty.join("no-cache"))
        .env("PATH", "/usr/bin:/bin")
        .args(["view"])
        .arg(&rrd)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    if !Path::new("/usr/bin/rerun").exists() {
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains("pip install rerun-sdk==0.36.3"), "{err}");
    }
}

/// The cached viewer of scripts/viewer-setup.sh, else one on PATH.
fn viewer() -> Option<PathBuf> {
    brainsad::cli::view::viewer()
}

/// Pixels of an RGB(A) PNG: (width, height, rgb triples).
fn decode_png(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    assert!(channels >= 3, "{:?}", info.color_type);
    let px = buf[..info.buffer_size()].chunks(channels).map(|c| [c[0], c[1], c[2]]).collect();
    (info.width, info.height, px)
}

#[test]
fn the_real_viewer_renders_a_smoke_run_headless() {
    // As root with apt-get (CI), install what is missing first, as the Slurm tests do; a
    // set-up that cannot complete (no registry) skips, saying why.
    let missing = viewer().is_none() || !Path::new("/usr/bin/xvfb-run").exists();
    let root = std::process::Command::new("id").arg("-u").output().is_ok_and(|o| o.stdout.starts_with(b"0"));
    if missing && root {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/viewer-setup.sh");
        let o = std::process::Command::new("bash").arg(&script).output().unwrap();
        if !o.status.success() {
            use std::io::Write as _;
            let _ = writeln!(
                std::io::stderr(),
                "SKIPPED the_real_viewer_renders_a_smoke_run_headless: {} failed: {}",
                script.display(),
                String::from_utf8_lossy(&o.stderr)
            );
            return;
        }
    }
    let (Some(viewer), true) = (viewer(), Path::new("/usr/bin/xvfb-run").exists()) else {
        eprintln!(
            "SKIPPED the_real_viewer_renders_a_smoke_run_headless: needs the Rerun viewer {} and xvfb-run with mesa's Vulkan driver; install them with scripts/viewer-setup.sh (as root for apt-get)",
            brainsad::cli::view::VIEWER_VERSION
        );
        return;
    };
    let runs = smoke_runs("trace-viewer", "combo-01-full");
    let rrd = runs[0].join("trace.rrd");
    let artefacts = Path::new(env!("CARGO_TARGET_TMPDIR")).join("artefacts");
    std::fs::create_dir_all(&artefacts).unwrap();
    let png = artefacts.join("trace-viewer-smoke.png");
    let _ = std::fs::remove_file(&png);
    let home = tempdir("trace-viewer-home");
    // The viewer takes its screenshot after its first frames, and under load the recording may
    // not have streamed in by then: once, beside the SUMO tests, the scene view showed the road
    // but no ego ("ego pixels 0"), and the same run passed alone. So up to 3 renders, each
    // checked in full; the test fails when none shows the recording.
    let mut failures = Vec::new();
    for attempt in 1..=3 {
        let _ = std::fs::remove_file(&png);
        match render_and_check(&viewer, &rrd, &png, &home) {
            Ok(()) => return,
            Err(why) => failures.push(format!("render {attempt}: {why}")),
        }
    }
    panic!("the viewer's screenshot did not show the recording:\n{}", failures.join("\n"));
}

/// One headless render of `rrd` to `png`, then the checks: the size, not blank, and the scene
/// view's grey road and red ego.
fn render_and_check(viewer: &Path, rrd: &Path, png: &Path, home: &Path) -> Result<(), String> {
    // --new: a viewer of its own even when one is listening on the default port. The viewer
    // 0.36.3 can panic while quitting after the screenshot ("Failed to take store hub"): the
    // exit code is not the test, the PNG is.
    // Niced: the software renderer takes every core for a few seconds, and the SUMO tests
    // running beside it should not wait for it.
    let o = std::process::Command::new("nice")
        .args(["-n", "19", "timeout", "300", "xvfb-run", "-a", "-s", "-screen 0 1600x900x24"])
        .arg(viewer)
        .args(["--new", "--window-size", "1600x900", "--screenshot-to"])
        .arg(png)
        .arg(rrd)
        // A viewer of its own state: a layout remembered from an earlier session would
        // override the recording's default blueprint.
        .env("XDG_CONFIG_HOME", home.join("config"))
        .env("XDG_DATA_HOME", home.join("data"))
        .env("XDG_CACHE_HOME", home.join("cache"))
        .output()
        .unwrap();
    if !png.is_file() {
        return Err(format!("no screenshot ({}): {}", o.status, String::from_utf8_lossy(&o.stderr)));
    }
    let (w, h, px) = decode_png(png);
    eprintln!("viewer screenshot: {} ({w}x{h})", png.display());
    if w < 1600 || h < 900 {
        return Err(format!("{w}x{h}"));
    }
    // Not blank: many colours, and the most common one (the background) under 90%.
    let mut counts = std::collections::HashMap::new();
    for p in &px {
        *counts.entry(*p).or_insert(0usize) += 1;
    }
    let top = counts.values().max().copied().unwrap_or(0);
    if counts.len() <= 200 || top >= px.len() * 9 / 10 {
        return Err(format!("{} colours, top {top} of {}", counts.len(), px.len()));
    }
    // The default layout's scene view (the left 40%, from under the top bar to the events)
    // draws the grey road and the red ego.
    let scene = |pred: &dyn Fn([u8; 3]) -> bool| {
        (0..h as usize)
            .filter(|y| *y > h as usize / 20 && *y < h as usize * 73 / 100)
            .flat_map(|y| (0..w as usize * 4 / 10).map(move |x| (x, y)))
            .filter(|(x, y)| pred(px[y * w as usize + x]))
            .count()
    };
    let road = scene(&|[r, g, b]| r > 110 && r < 190 && r.abs_diff(g) < 12 && g.abs_diff(b) < 12);
    let ego = scene(&|[r, g, b]| r > 170 && g < 70 && b < 70);
    if road <= 20_000 || ego <= 100 {
        return Err(format!("road pixels in the scene view: {road}, ego pixels: {ego}"));
    }
    Ok(())
}
