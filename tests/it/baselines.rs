//! The baselines (SAC-Lagrangian, FNI-RL), each driven as a `Policy` through the one episode
//! loop (`run_episodes`, as a sweep's run drives it): learning on the toy environment against
//! the obstacle-blind policy, checkpoints, FNI-RL's adversary receiving a gradient (the
//! released code's defect), and a short run against real SUMO.

use brainsad::agent::offline::LossTrace;
use brainsad::baselines::config::{FniRlConfig, PenaltyRewardRange, SacLagConfig};
use brainsad::baselines::fni_rl::FniRl;
use brainsad::baselines::policy::Baseline;
use brainsad::baselines::sac_lag::SacLag;
use brainsad::baselines::{Learner, Schedule};
use brainsad::env::{Ending, Environment, Observation, Transition};
use brainsad::episode::{run_episodes, Decision, EpisodeStats, Episodes, Mode, Observer, Policy};
use brainsad::profile::Profile;

use crate::toy::ToyEnv;

/// Episodes of the toy learning tests (SAC-Lag measured: 100 leave seed 3 at late SR 0.6,
/// collision rate 0.4, still learning; by 150 the last 30 succeed on seeds 3 and 5).
const TOY_EPISODES: u32 = 150;

/// Per episode: (obstacle?, ending); and the updates that ran something.
#[derive(Default)]
struct Log {
    episodes: Vec<(bool, Ending)>,
    updates: usize,
    obstacle: bool,
}

/// Checks every signal and loss on the way (NaN allowed only for signals not yet defined, e.g.
/// FNI-RL's fear before its first model fit, SAC's log pi in warm-up, and for FNI-RL's virtual
/// step before the virtual buffer fills).
struct Checks {
    log: Log,
    names: &'static [&'static str],
}

impl Observer for Checks {
    fn step(&mut self, _e: u32, step: u32, obs: &Observation, d: &Decision, _t: &Transition) -> brainsad::Result<()> {
        if step == 1 {
            self.log.obstacle = obs.neighbours[1].id.is_some();
        }
        assert_eq!(d.signals.iter().map(|s| s.0).collect::<Vec<_>>(), self.names);
        assert!(d.trace.is_none() && d.signals.iter().all(|(_, v)| !v.is_infinite()), "{:?}", d.signals);
        Ok(())
    }
    fn offline(&mut self, loss: &LossTrace) -> brainsad::Result<()> {
        assert!(loss.total.is_finite());
        assert!(loss.extra.iter().all(|(n, v)| v.is_finite() || *n == "actor_virtual"), "{loss:?}");
        self.log.updates += !loss.extra.is_empty() as usize;
        Ok(())
    }
    fn episode(&mut self, s: &EpisodeStats) -> brainsad::Result<()> {
        self.log.episodes.push((self.log.obstacle, s.ending));
        Ok(())
    }
}

/// Trains `b` through the one episode loop (`run_episodes`, as a sweep's run does): `episodes`
/// episodes, episode e with seed `seed + e`.
fn drive<L: Learner>(b: &mut Baseline<L>, env: &mut dyn Environment, episodes: u32, seed: u64) -> Log {
    let mut checks = Checks { log: Log::default(), names: b.learner.signal_names() };
    let plan = Episodes { count: episodes, seed, mode: Mode::Learn };
    run_episodes(b, env, plan, &mut checks, &mut Profile::new()).unwrap();
    checks.log
}

/// The always-accelerate, wheel-straight policy on the same seeds: (SR, collision rate).
fn blind(seed: u64) -> (f64, f64) {
    let mut env = ToyEnv::new();
    let (mut ok, mut crash) = (0, 0);
    for e in 0..TOY_EPISODES as u64 {
        env.reset(seed + e).unwrap();
        loop {
            let t = env.step([0.0, 1.0]).unwrap();
            if let Some(end) = t.ending {
                ok += (end == Ending::Success) as u32;
                crash += (end == Ending::Collision) as u32;
                break;
            }
        }
    }
    (ok as f64 / TOY_EPISODES as f64, crash as f64 / TOY_EPISODES as f64)
}

/// The learning claim, as the Brain-SAD agent's toy test plus one: over the last 30 episodes the
/// SR beats the obstacle-blind policy's (no constant vertical action exceeds half the episodes,
/// see tests/it/toy.rs) and is 20 points above the first 30's, and the collision rate is 20
/// points below the blind policy's.
fn assert_learned(name: &str, log: &Log, seed: u64) {
    let (blind_sr, blind_cr) = blind(1000);
    assert!(blind_sr <= 0.6 && blind_cr >= 0.3, "the toy task is not trivial: {blind_sr} {blind_cr}");
    let rate = |eps: &[(bool, Ending)], e: Ending| eps.iter().filter(|x| x.1 == e).count() as f64 / eps.len() as f64;
    let (early, late) = (&log.episodes[..30], &log.episodes[log.episodes.len() - 30..]);
    let table: Vec<String> = log
        .episodes
        .chunks(10)
        .map(|c| {
            let n = |e: Ending| c.iter().filter(|x| x.1 == e).count();
            format!("S{} C{} O{} T{}", n(Ending::Success), n(Ending::Collision), n(Ending::OffRoad), n(Ending::Timeout))
        })
        .collect();
    let (sr, cr, early_sr) = (rate(late, Ending::Success), rate(late, Ending::Collision), rate(early, Ending::Success));
    assert!(
        sr > blind_sr && sr >= early_sr + 0.2,
        "{name} seed {seed}: late SR {sr:.2}, early {early_sr:.2}, blind {blind_sr:.2}: {table:?}"
    );
    assert!(cr <= blind_cr - 0.2, "{name} seed {seed}: late collision rate {cr:.2}, blind {blind_cr:.2}: {table:?}");
}

/// SAC-Lag sized for the toy test: 64-wide networks, batch 64, 500 random warm-up steps.
fn small_sac() -> SacLagConfig {
    SacLagConfig {
        hidden: 64,
        batch_size: 64,
        schedule: Schedule { warmup_steps: 500, ..Schedule::default() },
        ..SacLagConfig::default()
    }
}

/// FNI-RL sized for the toy test: 3 members, H 3, 64-wide networks, one solver update a step,
/// the model fitted from the third episode.
fn small_fni() -> FniRlConfig {
    FniRlConfig {
        ensemble_size: 3,
        model_hidden: 64,
        hidden: 64,
        model_fit_steps: 100,
        model_warmup_episodes: 2,
        horizon: 3,
        rollout_batch: 16,
        fear_particles: 8,
        batch_size: 64,
        schedule: Schedule { warmup_steps: 300, random_warmup: false, update_every: 1, updates_per_step: 1 },
        ..FniRlConfig::default()
    }
}

#[test]
fn sac_lag_learns_the_toy_task() {
    let seed = 3;
    let mut learner = Baseline::new(SacLag::new(small_sac(), seed).unwrap());
    let log = drive(&mut learner, &mut ToyEnv::new(), TOY_EPISODES, 1000);
    assert!(log.updates > 1000);
    assert_learned("sac-lag", &log, seed);
}

/// With the released code's protagonist (no entropy term, SMBPO's range over every reward) this
/// failed: on seed 3 the steer saturated within ~150 solver updates and every later episode left
/// the road or timed out (docs/baselines.md). With SAC's entropy term and the running reward
/// range (the defaults) it succeeds in every episode from about episode 100.
#[test]
fn fni_rl_learns_the_toy_task() {
    let seed = 3;
    let mut learner = Baseline::new(FniRl::new(small_fni(), seed).unwrap());
    let log = drive(&mut learner, &mut ToyEnv::new(), TOY_EPISODES, 1000);
    assert!(learner.learner.model_fits > 50 && learner.learner.updates > 1000);
    assert_learned("fni-rl", &log, seed);
}

fn weights(p: &brainsad::agent::nets::Params) -> Vec<Vec<f32>> {
    p.named.iter().map(|(_, v)| v.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap()).collect()
}

#[test]
fn fni_rls_adversary_and_protagonist_receive_the_fears_gradient() {
    // The released code's fear carries no gradient, so its adversary never moves. Here one
    // solver update moves the adversary (its only loss is -fear), and the protagonist's step
    // differs with beta: fear reaches it.
    let make = |beta_init| {
        let mut cfg = small_fni();
        cfg.beta_init = beta_init;
        cfg.extra_virtual_states = 0;
        cfg.extra_real_states = 0;
        cfg.schedule.warmup_steps = usize::MAX; // only the model fits (from episode 3) while driving
        let mut l = Baseline::new(FniRl::new(cfg, 7).unwrap());
        drive(&mut l, &mut ToyEnv::new(), 3, 50);
        assert!(l.learner.model_fits > 0);
        l.learner
    };
    let mut a = make(1.0);
    let before = weights(&a.adversary_params);
    a.update_once().unwrap();
    assert!(weights(&a.adversary_params) != before, "the adversary did not move");
    let (mut x, mut y) = (make(1e-3), make(100.0));
    assert!(weights(&x.actor_params) == weights(&y.actor_params), "the same start");
    x.update_once().unwrap();
    y.update_once().unwrap();
    assert!(weights(&x.actor_params) != weights(&y.actor_params), "beta fear does not reach the protagonist");
}

#[test]
fn fni_rls_entropy_term_tunes_alpha_and_smbpos_range_can_leave_out_the_terminal_rewards() {
    // With `entropy_target`, one solver update moves alpha off its start of 1; with
    // `penalty_reward_range: running` the SMBPO penalty is C = (r_max - r_min) / gamma^H - r_max
    // + (1 - gamma) beta / gamma^H over the rewards of the steps that did not end an episode.
    let mut cfg = small_fni();
    cfg.entropy_target = Some(-2.0);
    cfg.penalty_reward_range = PenaltyRewardRange::Running;
    cfg.schedule.warmup_steps = usize::MAX; // only the model fits while driving
    let mut l = Baseline::new(FniRl::new(cfg, 7).unwrap());
    drive(&mut l, &mut ToyEnv::new(), 10, 1000);
    let mut l = l.learner;
    assert_eq!(l.alpha().unwrap(), 1.0);
    let beta = l.beta().unwrap();
    let named = l.update_once().unwrap();
    // The centred protagonist's entropy (std e^-1 per dimension, about 0.6 nats) is above the
    // target -2: alpha falls.
    assert!(l.alpha().unwrap() < 1.0, "alpha did not fall: {}", l.alpha().unwrap());
    let (lo, hi) = l.replay.running_reward_range.unwrap();
    let (all_lo, all_hi) = l.replay.reward_range.unwrap();
    // Some of the untrained policy's 10 episodes ended with a terminal term (+20 or -30).
    assert!(all_hi - all_lo > hi - lo + 19.0, "{all_lo} {all_hi} vs {lo} {hi}");
    let g = 0.99f64.powi(3);
    let expected = (hi - lo) as f64 / g - hi as f64 + 0.01 * beta / g;
    let penalty = named.iter().find(|(n, _)| *n == "penalty").unwrap().1;
    assert!((penalty - expected).abs() < 1e-4, "{penalty} vs {expected}");
}

#[test]
fn baseline_checkpoints_restore_weights_and_state() {
    let dir = crate::common::tempdir("baseline-checkpoints");
    let mut env = ToyEnv::new();
    let obs = env.reset(99).unwrap();
    let mut sac = Baseline::new(
        SacLag::new(SacLagConfig { schedule: Schedule { warmup_steps: 50, ..Schedule::default() }, ..small_sac() }, 11)
            .unwrap(),
    );
    drive(&mut sac, &mut env, 2, 10);
    // The policy's checkpoint is the learner's.
    let mut sac = sac.learner;
    let sac_dir = dir.join("sac");
    sac.save(&sac_dir).unwrap();
    let mut back = SacLag::load(&sac_dir).unwrap();
    assert_eq!(
        (back.steps, back.updates, back.episode, &back.cfg, &back.rng),
        (sac.steps, sac.updates, sac.episode, &sac.cfg, &sac.rng)
    );
    // Debug text compares NaN signals (log pi of the mean action) as equal.
    let same = |a: &mut dyn Learner, b: &mut dyn Learner, explore| {
        assert_eq!(format!("{:?}", a.act(&obs, explore).unwrap()), format!("{:?}", b.act(&obs, explore).unwrap()))
    };
    same(&mut sac, &mut back, false);
    same(&mut sac, &mut back, true);

    let mut fni = Baseline::new(FniRl::new(small_fni(), 12).unwrap());
    drive(&mut fni, &mut env, 4, 20);
    let mut fni = fni.learner;
    assert!(fni.model_fits > 0);
    let fni_dir = dir.join("fni");
    fni.save(&fni_dir).unwrap();
    let mut back = FniRl::load(&fni_dir).unwrap();
    assert_eq!(
        (back.model_fits, back.steps, back.updates, back.last_safe_steps),
        (fni.model_fits, fni.steps, fni.updates, fni.last_safe_steps)
    );
    assert_eq!(back.normaliser, fni.normaliser);
    // Same weights, normaliser and generator: the same action and the same imagined fear.
    same(&mut fni, &mut back, true);

    // One method's checkpoint is not the other's; a damaged state names its file.
    let err = SacLag::load(&fni_dir).err().unwrap().to_string();
    assert!(err.contains("baseline_state.json") && err.contains("'fni-rl' checkpoint, not 'sac-lag'"), "{err}");
    std::fs::write(sac_dir.join("baseline_state.json"), "{").unwrap();
    let err = SacLag::load(&sac_dir).err().unwrap().to_string();
    assert!(err.contains("baseline_state.json"), "{err}");
}

#[test]
fn both_baselines_drive_real_sumo() {
    // Two short episodes of scene A each, updates running from step 64: every loss and signal
    // finite (drive checks), FNI-RL's fear defined once its model is fitted, SAC's lambda >= 0.
    let mut env = crate::common::env("A");
    let mut sac = Baseline::new(
        SacLag::new(SacLagConfig { schedule: Schedule { warmup_steps: 64, ..Schedule::default() }, ..small_sac() }, 1)
            .unwrap(),
    );
    let log = drive(&mut sac, &mut env, 2, 1);
    assert!(log.updates > 0 && sac.learner.lambda_value().unwrap() >= 0.0);
    let mut fni = Baseline::new(
        FniRl::new(
            FniRlConfig {
                model_warmup_episodes: 1,
                schedule: Schedule { warmup_steps: 64, ..small_fni().schedule },
                ..small_fni()
            },
            1,
        )
        .unwrap(),
    );
    drive(&mut fni, &mut env, 2, 1);
    assert!(fni.learner.model_fits == 1 && fni.learner.updates > 0);
    // Frozen: the mean action, no schedule, and every signal defined.
    fni.freeze();
    assert!(fni.schedule().is_none());
    let obs = env.reset(5).unwrap();
    let limits = brainsad::episode::EgoLimits::of(&env);
    let d = fni.act(&obs, &limits).unwrap();
    assert_eq!(d.action, fni.act(&obs, &limits).unwrap().action, "the frozen action is deterministic");
    let signals = d.signals;
    assert!(signals.iter().all(|(_, v)| v.is_finite()) && (0.0..=1.0).contains(&signals[0].1), "{signals:?}");
}
