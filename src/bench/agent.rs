//! `brainsad bench agent`: the time of one online step (candidates, imagination, critics,
//! posterior, M-step) and of one offline update (eq 20) at the default sizes, on one thread,
//! with a breakdown and the achieved GFLOP/s next to a plain 1024^3 matmul's measured in the
//! same run; and PyTorch's times for the same shapes when scripts/bench/torch_agent.py has
//! been run (it installs torch itself and writes its figures to the cache).

use std::time::Instant;

use candle_core::{Device, Tensor};

use crate::agent::buffer::{Row, NO_BOUND};
use crate::agent::config::AgentConfig;
use crate::agent::posterior::{advantages, fear_cost, fit_eta_batch, posterior_weights};
use crate::agent::{Agent, ACTION_DIM};
use crate::env::observation::{Neighbour, OBS_DIM};
use crate::env::Observation;
use crate::error::Result;
use crate::rng::Rng;

#[derive(Debug, Clone)]
pub struct BenchAgentOptions {
    /// Repetitions of each measured operation.
    pub reps: usize,
    /// Threads for candle's matmuls (the targets are for one).
    pub threads: usize,
}

/// Median seconds of `reps` runs of `f` (after one warm-up run).
fn time<F: FnMut() -> Result<()>>(reps: usize, mut f: F) -> Result<f64> {
    f()?;
    let mut t = Vec::with_capacity(reps);
    for _ in 0..reps {
        let s = Instant::now();
        f()?;
        t.push(s.elapsed().as_secs_f64());
    }
    t.sort_by(f64::total_cmp);
    Ok(t[t.len() / 2])
}

fn random_observation(rng: &mut Rng) -> Observation {
    let mut state = [0f32; OBS_DIM];
    for v in state.iter_mut() {
        *v = rng.symmetric();
    }
    Observation {
        state,
        neighbours: std::array::from_fn(|i| Neighbour::empty(i, 50.0)),
        ego_speed: 8.0,
        speed_limit: 13.89,
        to_junction: 50.0,
        in_junction: false,
    }
}

pub fn run(args: &BenchAgentOptions) -> Result<()> {
    let dev = Device::Cpu;
    let cfg = AgentConfig::default();
    let (k, n, l, h) = (cfg.ensemble_size, cfg.candidates, cfg.horizon, cfg.hidden);
    println!(
        "bench agent: K = {k}, hidden = {h}, L = {l}, N_c = {n}, N_q = {}, batch = {}, threads = {}, matmuls: {}",
        cfg.critics,
        cfg.batch_size,
        args.threads,
        crate::experiment::provenance::MATMUL
    );

    // The plain matmul, for the machine's attainable GFLOP/s.
    let (mm, peak) = super::flops::plain_matmul(args.reps.min(10))?;
    println!("  plain 1024^3 matmul:           {:8.2} ms   {:6.1} GFLOP/s", mm * 1e3, peak);

    let mut agent = Agent::new(cfg.clone(), 1)?;
    let mut rng = Rng::new(2);
    // A buffer of synthetic rows, for the KL states and the offline update.
    for i in 0..2048u32 {
        let o = random_observation(&mut rng);
        let o2 = random_observation(&mut rng);
        agent.buffer.push(Row {
            s: o.state,
            a: [rng.symmetric(), rng.symmetric()],
            s_next: o2.state,
            r: rng.uniform(),
            c: rng.uniform(),
            fear: rng.uniform(),
            long: i % 2 == 0,
            y: false,
            col: i % 50 == 0,
            done: i % 100 == 99,
            episode: i / 100,
            step: i % 100,
            bound_next: NO_BOUND,
        });
    }
    agent.steps = cfg.warmup_steps;
    // Every part trains, as in a run's steady state (Section 3.4's stages all reached): the
    // online step's E-step and M-step over the current state and `online_batch` buffer states,
    // the offline update's model, gate, critics and short-term actor.
    agent.updates = cfg.m_step_from_update.max(cfg.critics_from_update).max(cfg.gate_from_update);
    let obs = random_observation(&mut rng);
    let s = obs.state;
    let st = Tensor::from_slice(&s, (1, OBS_DIM), &dev)?;

    // The online step's parts.
    let sample = time(args.reps, || {
        let (mu, ls) = agent.long.actor.dist(&st)?;
        let eps = Tensor::randn(0f32, 1.0, (n, ACTION_DIM), &dev)?;
        (mu.broadcast_add(&(ls.exp()?.broadcast_mul(&eps))?))?.tanh()?.sum_all()?.to_scalar::<f32>()?;
        Ok(())
    })?;
    let cands = Tensor::rand(-0.9f32, 0.9, (n, ACTION_DIM), &dev)?;
    let imagine = time(args.reps, || Ok(agent.imagine(&s, &cands).map(|_| ())?))?;
    let im_flops = super::flops::StepFlops::of(&cfg).imagination;
    // The E-step's critics as a learning step runs them: the current state and `online_batch`
    // buffer states, N_c candidates each, through the reward and cost ensembles. Timed both ways
    // in this run: the first layer at shared states (what runs, `agent::kernels::shared_state`) and on
    // every candidate's repeated row (the plain layer, the same values).
    let states = 1 + cfg.online_batch;
    let e_states: Vec<f32> = (0..states).flat_map(|_| random_observation(&mut rng).state).collect();
    let e_states = Tensor::from_vec(e_states, (states, OBS_DIM), &dev)?;
    let e_cands = Tensor::rand(-0.9f32, 0.9, (states * n, ACTION_DIM), &dev)?;
    let e_rep = crate::agent::nets::repeat_rows(&e_states, n)?;
    let pair = [&agent.long.reward_critics, &agent.long.cost_critics];
    let critics = time(args.reps, || {
        for c in pair {
            c.q_infer_at_states(&e_states, &e_cands, n)?.sum_all()?.to_scalar::<f32>()?;
        }
        Ok(())
    })?;
    let critics_plain = time(args.reps, || {
        for c in pair {
            c.q_infer(&e_rep, &e_cands)?.sum_all()?.to_scalar::<f32>()?;
        }
        Ok(())
    })?;
    // The posterior and the M-step at the same states, as the learning step runs them (one
    // eta shared by the states, `fit_eta_batch`, the default; the M-step over all of them).
    let q: Vec<f64> = (0..states * n).map(|i| (i as f64 * 0.37).sin()).collect();
    let fears: Vec<f64> = (0..states * n).map(|i| (i as f64 * 0.11).cos().abs()).collect();
    let posterior = time(args.reps, || {
        let psi: Vec<f64> = q.iter().zip(&fears).map(|(c, f)| fear_cost(*c, *f, 0.5, 0.99, true)).collect();
        let adv = advantages(&q, &psi, 0.3);
        let per_state: Vec<&[f64]> = adv.chunks(n).collect();
        let eta = fit_eta_batch(&per_state, 1.0, 0.1, cfg.eta_steps);
        std::hint::black_box(per_state.iter().flat_map(|a| posterior_weights(a, eta)).collect::<Vec<_>>());
        Ok(())
    })?;
    let w: Vec<f64> = q.chunks(n).flat_map(|qs| posterior_weights(qs, 1.0)).collect();
    let e_state_values = e_states.flatten_all()?.to_vec1::<f32>()?;
    let mstep = time(args.reps, || Ok(agent.m_step(&e_state_values, &e_cands, &w, cfg.kl_weight).map(|_| ())?))?;
    // The online step timed is the long-term one (candidates, imagination, gate, E-step,
    // M-step, the executed action), the step scripts/bench/torch_agent.py mirrors: the gate's
    // bias is raised so eq (4) always selects it. (Before, the random state's Fear made the gate
    // pick the short-term step on every call, which skips the E-step and M-step.) Set after the
    // parts above are timed; the offline update below still trains the gate (eq 17).
    agent.gate.set_bias(100.0)?;
    let (mut calls, mut long_calls) = (0usize, 0usize);
    let online = time(args.reps, || {
        let (_, trace) = agent.act(&obs, 6.0)?;
        calls += 1;
        long_calls += usize::from(trace.is_long());
        Ok(())
    })?;
    let gflops = im_flops / imagine / 1e9;
    println!(
        "  online step (act, long-term):  {:8.2} ms   (target < 12 ms; long-term on {long_calls} of {calls} calls)",
        online * 1e3
    );
    println!("    candidates:                  {:8.2} ms", sample * 1e3);
    println!(
        "    imagination:                 {:8.2} ms   {:6.1} GFLOP/s = {:.0}% of the plain matmul (target >= 70%)",
        imagine * 1e3,
        gflops,
        100.0 * gflops / peak
    );
    println!(
        "    {:<29}{:8.2} ms   (each state's row repeated per candidate: {:.2} ms, {:.2}x; {})",
        format!("E-step critics ({states} x {n}):"),
        critics * 1e3,
        critics_plain * 1e3,
        critics_plain / critics,
        if crate::agent::kernels::shared_state::available() {
            "first layer at shared states"
        } else {
            "the plain layer both times (no FMA here, or the mkl feature)"
        }
    );
    println!("    posterior (psi, eta, w):     {:8.2} ms   ({states} states)", posterior * 1e3);
    println!("    M-step (eq 11, one step):    {:8.2} ms   ({states} states)", mstep * 1e3);

    // The offline update on fixed batches.
    let batches = agent.sample_batches();
    let offline = time(args.reps, || Ok(agent.update_on(&batches).map(|_| ())?))?;
    println!("  offline update (eq 20):        {:8.2} ms   (target < 40 ms)", offline * 1e3);

    // PyTorch's figures for the same shapes: measured now, right after ours, when its venv exists
    // (scripts/bench/torch_agent.py makes it); otherwise those of its last run, if any.
    let torch = crate::env::sumo::cache_dir().join("bench-torch.json");
    let measured_now = run_torch(args.reps);
    let ours = online + offline / cfg.offline_every as f64;
    match std::fs::read_to_string(&torch) {
        Ok(text) => {
            let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
            let f = |k: &str| v.get(k).and_then(|x| x.as_f64()).unwrap_or(f64::NAN);
            println!(
                "  PyTorch {} ({}, {}):",
                v.get("torch").and_then(|x| x.as_str()).unwrap_or("?"),
                if measured_now { "measured in this run" } else { "an earlier run's figures" },
                torch.display()
            );
            println!("    1024^3 matmul {:.2} ms; imagination {:.2} ms (ours {:.2}); online step {:.2} ms (ours {:.2}); offline update {:.2} ms (ours {:.2})",
                f("matmul_ms"), f("imagination_ms"), imagine * 1e3, f("online_ms"), online * 1e3, f("offline_ms"), offline * 1e3);
            let theirs = (f("online_ms") + f("offline_ms") / cfg.offline_every as f64) / 1e3;
            println!(
                "  agent compute per environment step (online step + offline update / {}): ours {:.2} ms, PyTorch {:.2} ms: {:.2}x (target >= 1.5x)",
                cfg.offline_every,
                ours * 1e3,
                theirs * 1e3,
                theirs / ours
            );
        }
        Err(_) => {
            println!(
                "  agent compute per environment step (online step + offline update / {}): {:.2} ms",
                cfg.offline_every,
                ours * 1e3
            );
            println!("  PyTorch: not measured here (run scripts/bench/torch_agent.py once; it installs torch itself)")
        }
    }
    Ok(())
}

/// Runs scripts/bench/torch_agent.py with its own venv's Python when both exist (the script
/// writes its figures to the cache); true when it ran and succeeded.
fn run_torch(reps: usize) -> bool {
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/bench/torch_agent.py");
    let python = crate::env::sumo::cache_dir().join("bench-torch/bin/python3");
    if !script.exists() || !python.exists() {
        return false;
    }
    match std::process::Command::new(&python).arg(&script).args(["--reps", &reps.to_string()]).output() {
        Ok(out) if out.status.success() => true,
        Ok(out) => {
            eprintln!("bench agent: {} failed: {}", script.display(), String::from_utf8_lossy(&out.stderr).trim());
            false
        }
        Err(e) => {
            eprintln!("bench agent: cannot run {}: {e}", python.display());
            false
        }
    }
}
