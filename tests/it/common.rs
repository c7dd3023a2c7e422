//! Shared set-up: SUMO (installed once under a lock when missing), environments, rollouts.

use std::sync::OnceLock;

use brainsad::env::scripted::{Idm, Scripted};
use brainsad::env::sumo::{self, Sumo};
use brainsad::env::sumo_env::{EnvOptions, SumoEnv};
use brainsad::env::{Ending, Environment};
use brainsad::episode::csv::rollout;
use brainsad::episode::EpisodeStats;
use brainsad::scene::prepare::{self, CustomEgo};

pub fn sumo() -> &'static Sumo {
    static SUMO: OnceLock<Sumo> = OnceLock::new();
    SUMO.get_or_init(|| sumo::locate(None).expect("SUMO available or installable"))
}

pub fn env(scene: &str) -> SumoEnv {
    let s = sumo();
    let p = prepare::prepare(scene, s, &CustomEgo::default()).expect("scene prepares");
    SumoEnv::new(s, p, EnvOptions::default()).expect("SUMO starts")
}

pub fn idm(env: &SumoEnv, cautious: bool) -> Scripted {
    Scripted::Idm {
        idm: Idm { yield_oncoming: cautious, ..Idm::default() },
        max_accel: env.max_accel(),
        max_brake: env.max_brake(),
    }
}

/// Runs episodes and returns the summaries and the CSV text.
pub fn run(env: &mut SumoEnv, policy: &mut Scripted, seed: u64, episodes: u32) -> (Vec<EpisodeStats>, String) {
    let mut csv = Vec::new();
    let s = rollout(env, policy, seed, episodes, Some(&mut csv), |_| {}).expect("rollout runs");
    (s, String::from_utf8(csv).unwrap())
}

pub fn count(s: &[EpisodeStats], e: Ending) -> usize {
    s.iter().filter(|x| x.ending == e).count()
}

pub fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_brainsad"))
}

pub fn tempdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("brainsad-it-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A child process as /proc shows it.
#[derive(Debug)]
pub struct ChildProc {
    pub pid: u32,
    /// Its process group.
    pub pgrp: u32,
    /// Its command name ("sumo").
    pub comm: String,
    /// Its arguments, joined by spaces.
    pub cmdline: String,
}

/// The child processes of `parent`, from /proc/<p>/stat ("pid (comm) state ppid pgrp ...") and
/// /proc/<p>/cmdline.
pub fn children_of(parent: u32) -> Vec<ChildProc> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else { continue };
        // The name may hold spaces, so split at the last ')'.
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else { continue };
        let rest: Vec<&str> = stat[close + 1..].split_whitespace().collect();
        let (Ok(pid), Some(Ok(ppid)), Some(Ok(pgrp))) = (
            stat[..open].trim().parse::<u32>(),
            rest.get(1).map(|s| s.parse::<u32>()),
            rest.get(2).map(|s| s.parse::<u32>()),
        ) else {
            continue;
        };
        if ppid == parent {
            let cmdline = std::fs::read(e.path().join("cmdline")).unwrap_or_default();
            let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
            out.push(ChildProc { pid, pgrp, comm: stat[open + 1..close].to_string(), cmdline });
        }
    }
    out
}

/// Is `pid` still running (neither gone nor a zombie waiting to be reaped)?
pub fn running(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|stat| stat.rfind(')').map(|c| stat[c + 1..].trim_start().chars().next()))
        .flatten()
        .is_some_and(|state| state != 'Z' && state != 'X')
}
