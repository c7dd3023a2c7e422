//! The metrics on real SUMO episodes: Median-TTC tells a reckless driver from a cautious one on
//! the same seeds.

use brainsad::env::scripted::Scripted;
use brainsad::env::sumo_env::{EnvOptions, SumoEnv};
use brainsad::env::Environment;
use brainsad::episode::EpisodeStats;
use brainsad::experiment::metrics::Metrics;
use brainsad::experiment::tables::TableWriter;
use brainsad::scene::prepare::{self, CustomEgo};

use crate::common::*;

/// Drives `episodes` episodes of scene B (seeds 100, 101, ...) through the run tables and
/// returns their metrics.
fn drive(name: &str, policy: impl Fn(&SumoEnv) -> Scripted, episodes: u32) -> Metrics {
    let s = sumo();
    let scene = prepare::prepare("B", s, &CustomEgo::default()).unwrap();
    let mut env = SumoEnv::new(s, scene, EnvOptions { max_steps: Some(300), ..EnvOptions::default() }).unwrap();
    let mut p = policy(&env);
    let dir = tempdir(&format!("metrics-{name}"));
    let mut tables = TableWriter::new(&dir).unwrap();
    for e in 0..episodes {
        let mut obs = env.reset(100 + e as u64).unwrap();
        let mut steps = 0;
        loop {
            let a = p.act(&obs);
            let t = env.step(a).unwrap();
            steps += 1;
            tables.step(e, steps, &brainsad::episode::Decision::action(a), &t);
            if let Some(ending) = t.ending {
                let stats = EpisodeStats {
                    short_share: None,
                    episode: e,
                    seed: 100 + e as u64,
                    steps,
                    ending,
                    total_reward: 0.0,
                    total_cost: 0.0,
                    long_steps: 0,
                    mean_fear: f64::NAN,
                    start_time: 0.0,
                    end_time: t.info.time,
                };
                tables.end_episode(&stats).unwrap();
                break;
            }
            obs = t.obs;
        }
    }
    brainsad::experiment::metrics::of_run(&dir, false).unwrap().train
}

#[test]
fn median_ttc_separates_a_reckless_from_a_cautious_driver_on_the_same_seeds() {
    // Reckless: full throttle, never brakes. Cautious: IDM that waits for approaching traffic.
    let reckless = drive("reckless", |_| Scripted::Constant([0.0, 1.0]), 3);
    let cautious = drive("cautious", |env| idm(env, true), 3);
    let (r, c) = (reckless.median_ttc.unwrap(), cautious.median_ttc.unwrap());
    eprintln!("reckless: {reckless:?}\ncautious: {cautious:?}");
    // Measured (seeds 100-102, 300-step cap): reckless about 0.2 s, cautious about 0.4 s.
    assert!(r < 0.8 * c, "Median-TTC reckless {r:.3} s is not below cautious {c:.3} s");
    // Both drivers meet approaching traffic on nearly every step of scene B.
    assert!(reckless.no_approach.unwrap() < 50.0 && cautious.no_approach.unwrap() < 50.0);
    // The reckless driver is also faster and leaves the speed limit behind.
    assert!(reckless.slc < cautious.slc, "{} vs {}", reckless.slc, cautious.slc);
}
