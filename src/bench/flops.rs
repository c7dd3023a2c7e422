//! What a training step computes, in floating-point operations, counted from the networks'
//! shapes at a config's sizes (`AgentConfig`): an MLP layer on `rows` inputs is 2 * rows * in *
//! out, a backward pass twice its forward (the input and the weight gradients), biases,
//! activations and the posterior's arithmetic left out. The count is for the steady state a
//! 150-episode run spends nearly all its steps in: every part training, a long-term step (the
//! E-step and M-step over the current state and `online_batch` buffer states). With the
//! machine's plain matmul rate, measured in the same run, it gives the step's compute floor:
//! how fast the step could be if every matmul ran as fast as one large square one.
//! `bench train` prints it; `bench agent` uses the imagination's count for its rate.

use std::time::Instant;

use candle_core::{Device, Tensor};

use crate::agent::config::AgentConfig;
use crate::agent::ACTION_DIM;
use crate::env::observation::OBS_DIM;
use crate::error::Result;

/// FLOPs of an MLP forward on `rows` inputs: 2 * rows * sum(in * out).
pub fn mlp(rows: usize, sizes: &[usize]) -> f64 {
    2.0 * rows as f64 * sizes.windows(2).map(|w| (w[0] * w[1]) as f64).sum::<f64>()
}

/// A forward and its backward.
fn trained(rows: usize, sizes: &[usize]) -> f64 {
    3.0 * mlp(rows, sizes)
}

/// One critic on `states` x `per` candidates, the first layer at shared states when `shared`:
/// 2 * (states * S + states * per * A) * hidden for it, the other layers on every row.
fn critic_at_states(states: usize, per: usize, sizes: &[usize; 4], shared: bool) -> f64 {
    let rows = states * per;
    if !shared {
        return mlp(rows, sizes);
    }
    let s = OBS_DIM;
    let a = sizes[0] - s;
    2.0 * (states * s + rows * a) as f64 * sizes[1] as f64 + mlp(rows, &sizes[1..])
}

/// The networks' layer widths (src/agent/nets.rs's specs).
struct Shapes {
    model: [usize; 4],
    actor: [usize; 4],
    critic: [usize; 4],
    short_actor: [usize; 4],
}

impl Shapes {
    fn of(cfg: &AgentConfig) -> Self {
        let (s, a, h) = (OBS_DIM, ACTION_DIM, cfg.hidden);
        Shapes {
            model: [s + a, h, h, 2 * s + 1],
            actor: [s, h, h, 2 * a],
            critic: [s + a, h, h, 1],
            short_actor: [s, h, h, a],
        }
    }
}

/// One steady-state step's FLOPs by phase.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepFlops {
    /// Eq (2)-(3): L model steps over K members x N_c candidates, the old policy acting at the
    /// L - 1 imagined states.
    pub imagination: f64,
    /// The N_c candidates of the current state and of each buffer state (the actor's forward).
    pub candidates: f64,
    /// Eq (5)-(6): the reward and cost critic ensembles on every state's candidates.
    pub critics: f64,
    /// Eq (11): the actor's forward and backward on the states, the old policy's forward (KL).
    pub m_step: f64,
    /// Eq (16)-(19) once: the model, the long-term critics (the policy's next actions, the
    /// targets, the critics trained) and the short-term critic and actor (the actor's gradient
    /// goes back through the critic). The gate's loss (eq 17, a width-1 recurrence) is left out.
    pub offline_update: f64,
    /// Steps between offline updates.
    pub offline_every: usize,
}

impl StepFlops {
    /// The count for the computation this machine runs: the E-step's critics with their first
    /// layer at shared states where `agent::kernels::shared_state` runs (x86-64 with FMA).
    pub fn of(cfg: &AgentConfig) -> Self {
        Self::with_shared_states(cfg, crate::agent::kernels::shared_state::available())
    }

    /// The count with the E-step critics' first layer at shared states (`shared`: the states'
    /// part once per state, each candidate's action terms after it) or on every candidate's
    /// repeated row.
    pub fn with_shared_states(cfg: &AgentConfig, shared: bool) -> Self {
        let sh = Shapes::of(cfg);
        let (k, n, l, q, b) = (cfg.ensemble_size, cfg.candidates, cfg.horizon, cfg.critics, cfg.batch_size);
        let states = 1 + cfg.online_batch;
        let imagination = l as f64 * mlp(k * n, &sh.model) + l.saturating_sub(1) as f64 * mlp(k * n, &sh.actor);
        let model = trained(k * b, &sh.model);
        let long = mlp(b, &sh.actor) + 2.0 * q as f64 * (mlp(b, &sh.critic) + trained(b, &sh.critic));
        let short = mlp(b, &sh.short_actor)
            + q as f64 * (mlp(b, &sh.critic) + trained(b, &sh.critic))
            + trained(b, &sh.short_actor)
            + q as f64 * trained(b, &sh.critic);
        StepFlops {
            imagination,
            candidates: mlp(states, &sh.actor),
            critics: 2.0 * q as f64 * critic_at_states(states, n, &sh.critic, shared),
            m_step: trained(states, &sh.actor) + mlp(states, &sh.actor),
            offline_update: model + long + short,
            offline_every: cfg.offline_every.max(1),
        }
    }

    /// The E-step's matmuls: the candidates and the critics.
    pub fn e_step(&self) -> f64 {
        self.candidates + self.critics
    }

    /// The offline update's share of one environment step.
    pub fn offline_per_step(&self) -> f64 {
        self.offline_update / self.offline_every as f64
    }

    pub fn per_step(&self) -> f64 {
        self.imagination + self.e_step() + self.m_step + self.offline_per_step()
    }
}

/// The plain 1024^3 matmul's median time over `reps` runs (after one warm-up) and its GFLOP/s:
/// the rate the machine attains on one large square product, in this process's thread setting.
pub fn plain_matmul(reps: usize) -> Result<(f64, f64)> {
    let dev = Device::Cpu;
    let a = Tensor::randn(0f32, 1.0, (1024, 1024), &dev)?;
    let b = Tensor::randn(0f32, 1.0, (1024, 1024), &dev)?;
    let once = || -> Result<f64> {
        let t = Instant::now();
        a.matmul(&b)?.sum_all()?.to_scalar::<f32>()?;
        Ok(t.elapsed().as_secs_f64())
    };
    once()?;
    let mut t = (0..reps.max(1)).map(|_| once()).collect::<Result<Vec<f64>>>()?;
    t.sort_by(f64::total_cmp);
    let median = t[t.len() / 2];
    Ok((median, 2.0 * 1024f64.powi(3) / median / 1e9))
}

/// The compute section of `bench train`: the step's FLOPs by phase and, at `gflops`, the time its
/// matmuls take at the least; with `env_ms` of SUMO and TraCI a step, the step's floor.
pub fn floor_text(f: &StepFlops, gflops: f64, env_ms: f64) -> String {
    let m = |x: f64| x / 1e6;
    let compute_ms = f.per_step() / (gflops * 1e9) * 1e3;
    format!(
        "Compute, counted from the networks' shapes (steady state: every part training, a long-term step): imagination {:.1} MFLOP, E-step {:.1} (critics {:.1}), M-step {:.1}, offline update {:.1} every {} steps = {:.1} a step; {:.1} MFLOP a step in all. A plain 1024^3 matmul runs at {:.1} GFLOP/s here (measured now): at that rate the step's matmuls alone take {:.2} ms, and with this run's {:.2} ms of SUMO + TraCI the step cannot be faster than {:.2} ms.",
        m(f.imagination),
        m(f.e_step()),
        m(f.critics),
        m(f.m_step),
        m(f.offline_update),
        f.offline_every,
        m(f.offline_per_step()),
        m(f.per_step()),
        gflops,
        compute_ms,
        env_ms,
        compute_ms + env_ms
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_layer_is_two_flops_per_multiply_add() {
        // 3 rows through 4 -> 5 -> 1: 2 * 3 * (4*5 + 5*1) = 6 * 25 = 150.
        assert_eq!(mlp(3, &[4, 5, 1]), 150.0);
    }

    #[test]
    fn the_default_step_is_about_670_mflop() {
        // Defaults: S 29, A 2, hidden 256, K 5, N_c 32, L 5, N_q 2, online_batch 16, batch 64.
        // A row's forward: model 2*(31*256 + 256*256 + 256*59) = 2*88,576 = 177,152; actor
        // 2*(29*256 + 65,536 + 256*4) = 147,968; critic 2*(31*256 + 65,536 + 256) = 147,456;
        // short actor 2*(29*256 + 65,536 + 256*2) = 146,944.
        let f = StepFlops::with_shared_states(&AgentConfig::default(), false);
        // Imagination: 5 model steps on 160 rows + 4 actor calls on 160 rows
        // = 5*160*177,152 + 4*160*147,968 = 141,721,600 + 94,699,520 = 236,421,120.
        assert_eq!(f.imagination, 236_421_120.0);
        // Critics: 4 networks on 17*32 = 544 rows: 4*544*147,456 = 320,864,256.
        assert_eq!(f.critics, 320_864_256.0);
        // Candidates: 17 actor rows = 2,515,456. M-step: 4*17*147,968 = 10,061,824.
        assert_eq!(f.candidates, 2_515_456.0);
        assert_eq!(f.m_step, 10_061_824.0);
        // Offline: model 3*320*177,152 = 170,065,920; long 64*147,968 + 4*(64*147,456 +
        // 3*64*147,456) = 9,469,952 + 4*37,748,736 = 160,464,896; short 64*146,944 +
        // 2*37,748,736 + 3*64*146,944 + 2*3*64*147,456 = 9,404,416 + 75,497,472 + 28,213,248 +
        // 56,623,104 = 169,738,240; sum 500,269,056, a fifth a step: 100,053,811.2.
        assert_eq!(f.offline_update, 500_269_056.0);
        assert!((f.offline_per_step() - 100_053_811.2).abs() < 1e-3);
        // All: 236.42 + 2.52 + 320.86 + 10.06 + 100.05 = 669.92 MFLOP.
        assert!((f.per_step() / 1e6 - 669.916).abs() < 1e-3, "{}", f.per_step());
    }

    #[test]
    fn shared_states_take_the_critics_first_layer_down_to_the_states_and_the_actions() {
        // Per critic, the first layer on 544 repeated rows: 2*544*31*256 = 8,634,368; at
        // shared states 2*(17*29 + 544*2)*256 = 2*1,581*256 = 809,472. Four critics:
        // 4*(8,634,368 - 809,472) = 31,299,584 fewer, so 320,864,256 - 31,299,584 =
        // 289,564,672, and the step 669.9165 - 31.2996 = 638.6169 MFLOP.
        let f = StepFlops::with_shared_states(&AgentConfig::default(), true);
        assert_eq!(f.critics, 289_564_672.0);
        assert!((f.per_step() / 1e6 - 638.617).abs() < 1e-3, "{}", f.per_step());
    }

    #[test]
    fn the_floor_adds_the_environment_to_the_matmuls_at_the_rate() {
        // 669.9 MFLOP at 83.0 GFLOP/s = 8.07 ms; with 0.88 ms of SUMO, 8.95 ms.
        let f = StepFlops::with_shared_states(&AgentConfig::default(), false);
        let t = floor_text(&f, 83.0, 0.88);
        assert!(t.contains("669.9 MFLOP a step in all"), "{t}");
        assert!(t.contains("alone take 8.07 ms") && t.contains("faster than 8.95 ms"), "{t}");
    }
}
