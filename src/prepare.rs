//! From a scene argument (a built-in name, a scene YAML, or a user's .sumocfg) to a
//! [`PreparedScene`]: the SUMO files on disk and everything the environment needs to run them.
//!
//! Built-in and YAML scenes are compiled to plain XML and run through netconvert into a cache
//! directory keyed by a content hash of the scene and the SUMO version, built under a file lock
//! and moved into place when complete, so parallel runs share one build.

use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use crate::error::{Error, Result};
use crate::scene::{self, SceneDef};
use crate::sumo::{cache_dir, Sumo};

/// How the ego enters the simulation.
#[derive(Debug, Clone, PartialEq)]
pub enum EgoSource {
    /// A vehicle of the route files; `depart` (when known) lets reset jump there in one step.
    InRoutes { id: String, depart: Option<f64> },
    /// Inserted through TraCI on `route` at `depart` seconds.
    Insert { id: String, route: Vec<String>, depart: f64, depart_speed: f64 },
}

impl EgoSource {
    pub fn id(&self) -> &str {
        match self {
            EgoSource::InRoutes { id, .. } | EgoSource::Insert { id, .. } => id,
        }
    }
}

/// A scene ready to run.
#[derive(Debug, Clone)]
pub struct PreparedScene {
    pub name: String,
    /// Directory holding the SUMO files.
    pub dir: PathBuf,
    pub net_file: PathBuf,
    /// The scenario's own SUMO arguments (`-n .. -r ..` or `-c ..`), without the options
    /// brainsad adds to every run.
    pub scenario_args: Vec<String>,
    pub ego: EgoSource,
    pub max_steps: u32,
    pub sensing_radius: f64,
    /// The ego's physical limits (m/s^2), which scale the acceleration action.
    pub ego_accel: f64,
    pub ego_decel: f64,
    /// The ego's lateral speed limit (m/s), which scales the steer action.
    pub ego_lat_speed: f64,
    /// The ego's top speed, m/s.
    pub ego_max_speed: f64,
}

/// How a user names a custom scenario's ego.
#[derive(Debug, Clone, Default)]
pub struct CustomEgo {
    /// An existing vehicle id in the scenario's routes.
    pub id: Option<String>,
    /// Or a route (edge ids) to insert an ego on.
    pub route: Option<Vec<String>>,
    pub depart: f64,
}

fn hash_hex(parts: &[&str]) -> String {
    let mut h = Sha256::new();
    for p in parts {
        h.update(p.as_bytes());
        h.update([0]);
    }
    h.finalize().iter().take(8).map(|b| format!("{b:02x}")).collect()
}

fn write(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

/// Resolves a scene argument: a built-in name, a path to a scene .yaml, or a path to a
/// .sumocfg / .net.xml (a custom scenario, which needs `custom`).
pub fn prepare(arg: &str, sumo: &Sumo, custom: &CustomEgo) -> Result<PreparedScene> {
    let path = Path::new(arg);
    let lower = arg.to_ascii_lowercase();
    if lower.ends_with(".sumocfg") || lower.ends_with(".net.xml") {
        return prepare_custom(path, custom);
    }
    let def = if lower.ends_with(".yaml") || lower.ends_with(".yml") {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        scene::parse(&text, path)?
    } else {
        scene::builtin(arg).ok_or_else(|| {
            let names: Vec<&str> = scene::BUILTIN.iter().map(|(n, _)| *n).collect();
            Error::Usage(format!(
                "unknown scene '{arg}': use one of {names:?}, a scene .yaml, or a custom .sumocfg with --ego ID"
            ))
        })?
    };
    build(&def, sumo)
}

/// Compiles a scene definition and runs netconvert, reusing the cached build when the scene and
/// the SUMO version are unchanged.
pub fn build(def: &SceneDef, sumo: &Sumo) -> Result<PreparedScene> {
    let canonical = serde_yaml::to_string(def).expect("scene serialises");
    let key = hash_hex(&[&canonical, &sumo.version]);
    let scenes = cache_dir().join("scenes");
    std::fs::create_dir_all(&scenes).map_err(|e| Error::io(&scenes, e))?;
    let dir = scenes.join(format!("{}-{key}", def.name));
    if !dir.join("scene.net.xml").is_file() {
        let lock_path = scenes.join(format!("{}-{key}.lock", def.name));
        let lock = std::fs::File::create(&lock_path).map_err(|e| Error::io(&lock_path, e))?;
        lock.lock().map_err(|e| Error::io(&lock_path, e))?;
        if !dir.join("scene.net.xml").is_file() {
            let staging = scenes.join(format!("{}-{key}.partial-{}", def.name, std::process::id()));
            let _ = std::fs::remove_dir_all(&staging);
            std::fs::create_dir_all(&staging).map_err(|e| Error::io(&staging, e))?;
            write(&staging.join("scene.nod.xml"), &def.nodes_xml())?;
            write(&staging.join("scene.edg.xml"), &def.edges_xml())?;
            write(&staging.join("scene.rou.xml"), &def.routes_xml())?;
            write(&staging.join("scene.yaml"), &canonical)?;
            write(
                &staging.join("scene.sumocfg"),
                "<configuration>\n  <input>\n    <net-file value=\"scene.net.xml\"/>\n    <route-files value=\"scene.rou.xml\"/>\n  </input>\n</configuration>\n",
            )?;
            let out = sumo
                .command(&sumo.netconvert)
                .current_dir(&staging)
                .args(["-n", "scene.nod.xml", "-e", "scene.edg.xml", "-o", "scene.net.xml"])
                .args(["--no-turnarounds", "true", "--offset.disable-normalization", "true"])
                .args(["--no-warnings", "true"])
                .output()
                .map_err(|e| Error::Sumo(format!("{} failed to start: {e}", sumo.netconvert.display())))?;
            if !out.status.success() {
                return Err(Error::Sumo(format!(
                    "netconvert failed on scene '{}' ({}):\n{}",
                    def.name,
                    out.status,
                    String::from_utf8_lossy(&out.stderr).trim_end()
                )));
            }
            std::fs::rename(&staging, &dir).map_err(|e| Error::io(&dir, e))?;
        }
    }
    let ego = def.ego_vtype();
    Ok(PreparedScene {
        name: def.name.clone(),
        net_file: dir.join("scene.net.xml"),
        scenario_args: vec![
            "-n".into(),
            dir.join("scene.net.xml").display().to_string(),
            "-r".into(),
            dir.join("scene.rou.xml").display().to_string(),
        ],
        dir,
        ego: EgoSource::InRoutes { id: "ego".into(), depart: Some(def.ego.depart) },
        max_steps: def.max_steps,
        sensing_radius: def.sensing_radius,
        ego_accel: ego.accel,
        ego_decel: ego.decel,
        ego_lat_speed: ego.max_speed_lat,
        ego_max_speed: ego.max_speed,
    })
}

/// The `value` of `<key value=".."/>` anywhere in a .sumocfg.
fn sumocfg_value(doc: &roxmltree::Document, key: &str) -> Option<String> {
    doc.descendants().find(|n| n.has_tag_name(key)).and_then(|n| n.attribute("value")).map(str::to_string)
}

/// A user's own scenario: a .sumocfg (or a .net.xml with a .rou.xml beside it) plus the ego.
pub fn prepare_custom(path: &Path, custom: &CustomEgo) -> Result<PreparedScene> {
    if !path.is_file() {
        return Err(Error::scene(path, "no such file"));
    }
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
    let dir = dir.canonicalize().map_err(|e| Error::io(&dir, e))?;
    let name = path.file_name().unwrap().to_string_lossy().to_string();
    let (net_file, scenario_args) = if name.to_ascii_lowercase().ends_with(".sumocfg") {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let doc = roxmltree::Document::parse(&text).map_err(|e| Error::scene(path, format!("not XML: {e}")))?;
        let net = sumocfg_value(&doc, "net-file")
            .ok_or_else(|| Error::scene(path, "no <net-file value=...> in the configuration"))?;
        let net = net.split(',').next().unwrap_or_default().trim().to_string();
        (dir.join(net), vec!["-c".to_string(), dir.join(&name).display().to_string()])
    } else {
        let stem = name.trim_end_matches(".net.xml");
        let rou = dir.join(format!("{stem}.rou.xml"));
        let mut args = vec!["-n".to_string(), dir.join(&name).display().to_string()];
        if rou.is_file() {
            args.extend(["-r".to_string(), rou.display().to_string()]);
        } else if custom.route.is_none() {
            return Err(Error::scene(path, format!("no {} beside it and no --ego-route to insert an ego on", rou.display())));
        }
        (dir.join(&name), args)
    };
    if !net_file.is_file() {
        return Err(Error::scene(path, format!("its network {} does not exist", net_file.display())));
    }
    let ego = match (&custom.id, &custom.route) {
        (_, Some(route)) => EgoSource::Insert {
            id: custom.id.clone().unwrap_or_else(|| "ego".into()),
            route: route.clone(),
            depart: custom.depart,
            depart_speed: 0.0,
        },
        (Some(id), None) => EgoSource::InRoutes { id: id.clone(), depart: None },
        (None, None) => {
            return Err(Error::scene(
                path,
                "a custom scenario needs its ego: --ego ID (a vehicle in its routes) or --ego-route EDGE,EDGE,...",
            ))
        }
    };
    Ok(PreparedScene {
        name: name.trim_end_matches(".sumocfg").trim_end_matches(".net.xml").to_string(),
        dir,
        net_file,
        scenario_args,
        ego,
        max_steps: 600,
        sensing_radius: 50.0,
        ego_accel: 3.0,
        ego_decel: 6.0,
        ego_lat_speed: 1.5,
        ego_max_speed: 16.67,
    })
}

impl PreparedScene {
    /// The whole SUMO argument list for one run. `load` does not keep options across a reload,
    /// so every reset passes all of them again, the new seed included.
    pub fn sumo_args(&self, seed: u64) -> Vec<String> {
        let mut a = self.scenario_args.clone();
        for (k, v) in [
            ("--seed", seed.to_string()),
            ("--step-length", "0.1".to_string()),
            ("--collision.check-junctions", "true".to_string()),
            ("--collision.action", "warn".to_string()),
            ("--collision.mingap-factor", "0".to_string()),
            ("--time-to-teleport", "-1".to_string()),
            ("--lateral-resolution", "0.8".to_string()),
            ("--max-depart-delay", "1".to_string()),
            ("--no-step-log", "true".to_string()),
            ("--no-warnings", "true".to_string()),
            ("--duration-log.disable", "true".to_string()),
        ] {
            a.push(k.to_string());
            a.push(v);
        }
        a
    }
}
