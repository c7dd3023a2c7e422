//! From a scene argument (a built-in name, a scene YAML, or a user's .sumocfg) to a
//! [`PreparedScene`]: the SUMO files on disk and everything the environment needs to run them.
//!
//! Built-in and YAML scenes are compiled to plain XML and run through netconvert into a cache
//! directory keyed by a content hash of the scene and the SUMO version, built under a file lock
//! and moved into place when complete, so parallel runs share one build.
//!
//! Custom scenarios run as shipped, with what sublane simulation needs mended in a prepared
//! copy (lane-change models that SUMO refuses under `--lateral-resolution` rewritten to SL2015,
//! announced in a one-line notice), the ego's own vType limits read from its route files, its
//! id or route checked before SUMO starts, and `unregulated` junctions announced.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use crate::env::release::Release;
use crate::env::sumo::{cache_dir, Sumo};
use crate::error::{Error, Result};
use crate::scene::{self, SceneDef};

/// How the ego enters the simulation.
#[derive(Debug, Clone, PartialEq)]
pub enum EgoSource {
    /// A vehicle of the route files; `depart` (when known) lets reset jump there in one step.
    /// `depart_by`: the latest time it can depart (a flow's end), when its depart time is not
    /// fixed; reset gives up, naming the vehicles that do exist, after that.
    InRoutes { id: String, depart: Option<f64>, depart_by: Option<f64> },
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
    /// One-line notices about how the scenario was prepared (printed when prepared).
    pub notices: Vec<String>,
    /// Sudden vehicles released by the ego's approach (`env::release`); none in a custom
    /// scenario.
    pub releases: Vec<Release>,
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
    let releases = def
        .sudden
        .iter()
        .filter_map(|v| {
            let distance = v.release_distance?;
            Some(Release {
                id: v.id.clone(),
                route: format!("r_{}", v.id),
                edges: v.route.clone(),
                vtype: v.vtype.clone(),
                lane: format!("{}_0", v.route[0]),
                speed: v.speed,
                distance,
                meet_delay: v.meet_delay,
            })
        })
        .collect();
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
        ego: EgoSource::InRoutes { id: "ego".into(), depart: Some(def.ego.depart), depart_by: None },
        max_steps: def.max_steps,
        sensing_radius: def.sensing_radius,
        ego_accel: ego.accel,
        ego_decel: ego.decel,
        ego_lat_speed: ego.max_speed_lat,
        ego_max_speed: ego.max_speed,
        notices: Vec::new(),
        releases,
    })
}

/// The `value` of `<key value=".."/>` anywhere in a .sumocfg.
fn sumocfg_value(doc: &roxmltree::Document, key: &str) -> Option<String> {
    doc.descendants().find(|n| n.has_tag_name(key)).and_then(|n| n.attribute("value")).map(str::to_string)
}

/// Lane-change models without sublane support, which SUMO refuses under
/// `--lateral-resolution` ("Lane change model 'LC2013' is not compatible with sublane
/// simulation"); rewritten to SL2015, the sublane model, in the prepared copy.
pub const NON_SUBLANE_MODELS: &[&str] = &["LC2013", "LC2013_CC", "DK2008"];

/// Rewrites every `laneChangeModel="<non-sublane model>"` to SL2015; returns the new text
/// and the models replaced (None when there was nothing to rewrite).
pub fn rewrite_lane_change_models(text: &str) -> Option<(String, Vec<String>)> {
    const KEY: &str = "laneChangeModel";
    let mut out = String::with_capacity(text.len());
    let mut replaced = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find(KEY) {
        let (head, tail) = rest.split_at(i + KEY.len());
        out.push_str(head);
        rest = tail;
        // = then a quoted value, with optional spaces.
        let t = rest.trim_start();
        let Some(t) = t.strip_prefix('=') else { continue };
        let t = t.trim_start();
        let Some(q) = t.chars().next().filter(|c| *c == '"' || *c == '\'') else { continue };
        let Some(end) = t[1..].find(q) else { continue };
        let value = &t[1..1 + end];
        if NON_SUBLANE_MODELS.contains(&value) {
            out.push_str(&format!("={q}SL2015{q}"));
            if !replaced.iter().any(|r| r == value) {
                replaced.push(value.to_string());
            }
            rest = &t[end + 2..];
        }
    }
    out.push_str(rest);
    (!replaced.is_empty()).then_some((out, replaced))
}

/// The ego's physical limits, from its vType (SUMO's defaults where the vType leaves them out).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VTypeLimits {
    pub accel: f64,
    pub decel: f64,
    pub max_speed: f64,
    pub max_speed_lat: f64,
}

impl Default for VTypeLimits {
    /// SUMO's defaults for a passenger car.
    fn default() -> Self {
        VTypeLimits { accel: 2.6, decel: 4.5, max_speed: 55.56, max_speed_lat: 1.0 }
    }
}

/// What a scenario's route files say about its vehicles.
#[derive(Debug, Default)]
struct RouteIndex {
    vtypes: HashMap<String, VTypeLimits>,
    /// (id, vType, depart) of `<vehicle>` and `<trip>` elements.
    vehicles: Vec<(String, Option<String>, Option<f64>)>,
    /// (id, vType, begin, end) of `<flow>` elements, whose vehicles are `id.N`.
    flows: Vec<(String, Option<String>, f64, f64)>,
}

impl RouteIndex {
    fn read(&mut self, text: &str) {
        let Ok(doc) = roxmltree::Document::parse(text) else { return };
        let num = |n: &roxmltree::Node, k: &str| n.attribute(k).and_then(|v| v.trim().parse::<f64>().ok());
        for n in doc.descendants().filter(|n| n.is_element()) {
            let id = n.attribute("id").unwrap_or_default().to_string();
            let vtype = n.attribute("type").map(str::to_string);
            match n.tag_name().name() {
                "vType" => {
                    let d = VTypeLimits::default();
                    self.vtypes.insert(
                        id,
                        VTypeLimits {
                            accel: num(&n, "accel").unwrap_or(d.accel),
                            decel: num(&n, "decel").unwrap_or(d.decel),
                            max_speed: num(&n, "maxSpeed").unwrap_or(d.max_speed),
                            max_speed_lat: num(&n, "maxSpeedLat").unwrap_or(d.max_speed_lat),
                        },
                    );
                }
                "vehicle" | "trip" => self.vehicles.push((id, vtype, num(&n, "depart"))),
                "flow" => {
                    self.flows.push((id, vtype, num(&n, "begin").unwrap_or(0.0), num(&n, "end").unwrap_or(3600.0)))
                }
                _ => {}
            }
        }
    }

    fn limits(&self, vtype: Option<&str>) -> VTypeLimits {
        self.vtypes.get(vtype.unwrap_or("DEFAULT_VEHTYPE")).copied().unwrap_or_default()
    }

    /// Up to `n` vehicle ids of the route files nearest to `id` by spelling (flows as `f.N`).
    fn nearest_ids(&self, id: &str, n: usize) -> Vec<String> {
        let mut ids: Vec<String> =
            self.vehicles.iter().map(|v| v.0.clone()).chain(self.flows.iter().map(|f| format!("{}.N", f.0))).collect();
        ids.sort_by_key(|k| (crate::env::network::edit_distance(k, id), k.clone()));
        ids.dedup();
        ids.truncate(n);
        ids
    }
}

/// A list option of a .sumocfg (`route-files`, `additional-files`): its paths, relative to `dir`.
fn sumocfg_files(doc: &roxmltree::Document, key: &str, dir: &Path) -> Vec<PathBuf> {
    sumocfg_value(doc, key)
        .map(|v| v.split([',', ' ']).map(str::trim).filter(|p| !p.is_empty()).map(|p| dir.join(p)).collect())
        .unwrap_or_default()
}

/// A user's own scenario: a .sumocfg (or a .net.xml with a .rou.xml beside it) plus the ego.
pub fn prepare_custom(path: &Path, custom: &CustomEgo) -> Result<PreparedScene> {
    if !path.is_file() {
        return Err(Error::scene(path, "no such file"));
    }
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
    let dir = if dir.as_os_str().is_empty() { PathBuf::from(".") } else { dir };
    let dir = dir.canonicalize().map_err(|e| Error::io(&dir, e))?;
    let name = path.file_name().unwrap().to_string_lossy().to_string();
    let is_cfg = name.to_ascii_lowercase().ends_with(".sumocfg");
    // The network and the files that may hold vTypes and vehicles.
    let (net_file, route_files, additional_files) = if is_cfg {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let doc = roxmltree::Document::parse(&text).map_err(|e| Error::scene(path, format!("not XML: {e}")))?;
        let net = sumocfg_value(&doc, "net-file")
            .ok_or_else(|| Error::scene(path, "no <net-file value=...> in the configuration"))?;
        let net = net.split(',').next().unwrap_or_default().trim().to_string();
        (dir.join(net), sumocfg_files(&doc, "route-files", &dir), sumocfg_files(&doc, "additional-files", &dir))
    } else {
        let stem = name.trim_end_matches(".net.xml");
        let rou = dir.join(format!("{stem}.rou.xml"));
        let routes = if rou.is_file() {
            vec![rou]
        } else if custom.route.is_none() {
            return Err(Error::scene(
                path,
                format!("no {} beside it and no --ego-route to insert an ego on", rou.display()),
            ));
        } else {
            Vec::new()
        };
        (dir.join(&name), routes, Vec::new())
    };
    if !net_file.is_file() {
        return Err(Error::scene(path, format!("its network {} does not exist", net_file.display())));
    }
    let net = crate::env::network::Network::load(&net_file)?;
    let mut notices = Vec::new();
    if !net.unregulated.is_empty() {
        let mut ids = net.unregulated.clone();
        ids.sort();
        let shown: Vec<&str> = ids.iter().take(8).map(String::as_str).collect();
        notices.push(format!(
            "{}: {} junction(s) of type 'unregulated' ({}{}): SUMO never registers collisions on them; brainsad's own box check (the ego against every vehicle, each step) still ends an episode on contact there",
            net_file.display(),
            ids.len(),
            shown.join(", "),
            if ids.len() > shown.len() { ", ..." } else { "" }
        ));
    }

    // Route and additional files: indexed for the ego, and copied with non-sublane lane-change
    // models rewritten where they declare one.
    let mut index = RouteIndex::default();
    let prepared = |files: &[PathBuf],
                    index: &mut RouteIndex,
                    notices: &mut Vec<String>|
     -> Result<(Vec<PathBuf>, bool)> {
        let mut out = Vec::new();
        let mut rewritten_any = false;
        for (i, f) in files.iter().enumerate() {
            let Ok(text) = std::fs::read_to_string(f) else {
                out.push(f.clone()); // gzipped or unreadable: SUMO reads it as it is
                continue;
            };
            index.read(&text);
            match rewrite_lane_change_models(&text) {
                Some((new_text, models)) => {
                    let key = hash_hex(&[&f.display().to_string(), &new_text]);
                    let copy_dir =
                        cache_dir().join("custom").join(format!("{}-{key}", name.trim_end_matches(".sumocfg")));
                    std::fs::create_dir_all(&copy_dir).map_err(|e| Error::io(&copy_dir, e))?;
                    let copy = copy_dir.join(format!("{i}-{}", f.file_name().unwrap_or_default().to_string_lossy()));
                    // Keyed by content, so an existing copy is the same; otherwise written beside
                    // and renamed, so a parallel run's SUMO never reads half a file.
                    if !copy.is_file() {
                        let partial = copy_dir.join(format!("{i}.partial-{}", std::process::id()));
                        write(&partial, &new_text)?;
                        std::fs::rename(&partial, &copy).map_err(|e| Error::io(&copy, e))?;
                    }
                    notices.push(format!(
                        "{}: laneChangeModel {} rewritten to SL2015 in the prepared copy {} (SUMO refuses {} under sublane simulation, which brainsad's steering needs)",
                        f.display(),
                        models.join(", "),
                        copy.display(),
                        if models.len() == 1 { "it" } else { "them" }
                    ));
                    out.push(copy);
                    rewritten_any = true;
                }
                None => out.push(f.clone()),
            }
        }
        Ok((out, rewritten_any))
    };
    let (routes, routes_rewritten) = prepared(&route_files, &mut index, &mut notices)?;
    let (additionals, additionals_rewritten) = prepared(&additional_files, &mut index, &mut notices)?;
    let join = |v: &[PathBuf]| v.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(",");
    let mut scenario_args = if is_cfg {
        vec!["-c".to_string(), dir.join(&name).display().to_string()]
    } else {
        vec!["-n".to_string(), net_file.display().to_string()]
    };
    // On the command line these override the configuration's own lists.
    if !routes.is_empty() && (routes_rewritten || !is_cfg) {
        scenario_args.extend(["--route-files".to_string(), join(&routes)]);
    }
    if additionals_rewritten {
        scenario_args.extend(["--additional-files".to_string(), join(&additionals)]);
    }

    let (ego, limits) = match (&custom.id, &custom.route) {
        (_, Some(route)) => {
            net.check_route(route)
                .map_err(|m| Error::scene(&net_file, format!("the ego's route {}: {m}", route.join(","))))?;
            let ego = EgoSource::Insert {
                id: custom.id.clone().unwrap_or_else(|| "ego".into()),
                route: route.clone(),
                depart: custom.depart,
                depart_speed: 0.0,
            };
            (ego, index.limits(None))
        }
        (Some(id), None) => {
            if let Some((_, vtype, depart)) = index.vehicles.iter().find(|v| &v.0 == id) {
                (
                    EgoSource::InRoutes { id: id.clone(), depart: *depart, depart_by: None },
                    index.limits(vtype.as_deref()),
                )
            } else if let Some((_, vtype, begin, end)) = index.flows.iter().find(|f| {
                id.strip_prefix(f.0.as_str())
                    .and_then(|r| r.strip_prefix('.'))
                    .is_some_and(|n| n.parse::<u64>().is_ok())
            }) {
                (
                    EgoSource::InRoutes { id: id.clone(), depart: Some(*begin), depart_by: Some(*end) },
                    index.limits(vtype.as_deref()),
                )
            } else {
                let files = route_files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ");
                return Err(Error::scene(
                    path,
                    format!(
                        "--ego '{id}': no such vehicle in its route files ({files}); nearest ids there: {}",
                        index.nearest_ids(id, 8).join(", ")
                    ),
                ));
            }
        }
        (None, None) => {
            return Err(Error::scene(
                path,
                "a custom scenario needs its ego: --ego ID (a vehicle in its routes) or --ego-route EDGE,EDGE,...",
            ))
        }
    };
    for n in &notices {
        eprintln!("brainsad: note: {n}");
    }
    Ok(PreparedScene {
        name: name.trim_end_matches(".sumocfg").trim_end_matches(".net.xml").to_string(),
        dir,
        net_file,
        scenario_args,
        ego,
        max_steps: 600,
        sensing_radius: 50.0,
        ego_accel: limits.accel,
        ego_decel: limits.decel,
        ego_lat_speed: limits.max_speed_lat,
        ego_max_speed: limits.max_speed,
        notices,
        releases: Vec::new(),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_sublane_lane_change_models_are_rewritten() {
        let text = r#"<routes><vType id="a" laneChangeModel="LC2013" accel="2"/><vType id="b" laneChangeModel = 'DK2008'/><vType id="c" laneChangeModel="SL2015"/></routes>"#;
        let (out, models) = rewrite_lane_change_models(text).unwrap();
        assert_eq!(models, ["LC2013", "DK2008"]);
        assert_eq!(
            out,
            r#"<routes><vType id="a" laneChangeModel="SL2015" accel="2"/><vType id="b" laneChangeModel='SL2015'/><vType id="c" laneChangeModel="SL2015"/></routes>"#
        );
        assert!(rewrite_lane_change_models(r#"<vType id="c" laneChangeModel="SL2015"/>"#).is_none());
    }

    #[test]
    fn route_index_reads_vtypes_vehicles_and_flows() {
        let mut ix = RouteIndex::default();
        ix.read(r#"<routes><vType id="t" accel="1.5" maxSpeed="15"/><vehicle id="Auto" type="t" depart="12.5"/><flow id="f" begin="3" end="90"/></routes>"#);
        let l = ix.limits(Some("t"));
        assert_eq!((l.accel, l.decel, l.max_speed, l.max_speed_lat), (1.5, 4.5, 15.0, 1.0));
        assert_eq!(ix.vehicles[0], ("Auto".to_string(), Some("t".to_string()), Some(12.5)));
        assert_eq!(ix.nearest_ids("auto", 1), ["Auto"]);
        assert_eq!(ix.flows[0].2, 3.0);
    }
}
