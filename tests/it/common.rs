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
