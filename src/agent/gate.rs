//! The gate part (eq 4): the NE and 5-HT signals of the current episode, eq (4)'s seven
//! trainable parameters (raw eta_NE, gamma_NE, eta_5HT, gamma_5HT through a sigmoid, then
//! W_5HT, W_NE and the bias as they are) and their optimiser; the policy selection of each step
//! and the gate's loss, eq (17).

use candle_core::{Result, Tensor, Var};
use candle_nn::Optimizer;

use crate::agent::adam::Adam;

use super::adamw;
use super::config::{GateConfig, GateMode};
use super::params::{Params, Vb};
use crate::agent::buffer::Row;
use crate::agent::fear::{gate_step, sigmoid, signals_after, GateParams, Signals};
use crate::agent::losses::{gate_loss, GateTensors};
use crate::rng::Rng;

pub struct Gate {
    pub raw: [Var; 7],
    pub params: Params,
    /// `raw` read out (refreshed after every step of `opt`).
    pub values: GateParams,
    /// This episode's signals (0.5 / 0.5 at its start).
    pub signals: Signals,
    /// `GateConfig::gate_hold_steps`.
    pub hold_steps: usize,
    /// Steps since the short-term policy last acted in this episode (None: not yet).
    since_short: Option<usize>,
    pub opt: Adam,
}

fn logit(p: f64) -> f32 {
    (p / (1.0 - p)).ln() as f32
}

/// The hold (`AgentConfig::gate_hold_steps`): eq (4)'s choice `long`, unless eq (4) last chose
/// the short-term policy `since_short` steps before the previous one (0 = the previous step)
/// and that is fewer than `hold`. `hold` 0 is eq (4) itself.
pub fn held_choice(long: bool, since_short: Option<usize>, hold: usize) -> bool {
    long && since_short.is_none_or(|n| n >= hold)
}

impl Gate {
    /// From `vb` = `gate` (parameters `gate.eta_ne`, ...), started at the config's values.
    pub fn new(cfg: &GateConfig, vb: Vb) -> Result<Self> {
        let (e0, g0) = (logit(cfg.gate_eta_init), logit(cfg.gate_gamma_init));
        let (w0, b0) = (cfg.gate_w_init as f32, cfg.gate_bias_init as f32);
        let mut params = Params::default();
        let mut raw = Vec::new();
        for (name, v) in [
            ("eta_ne", e0),
            ("gamma_ne", g0),
            ("eta_5ht", e0),
            ("gamma_5ht", g0),
            ("w_5ht", w0),
            ("w_ne", w0),
            ("bias", b0),
        ] {
            raw.push(vb.scalar(name, v, &mut params)?);
        }
        let raw: [Var; 7] = raw.try_into().map_err(|_| candle_core::Error::Msg("gate".into()))?;
        let opt = adamw(params.vars(), cfg.lr_gate)?;
        let values =
            GateParams { eta_ne: 0.0, gamma_ne: 0.0, eta_5ht: 0.0, gamma_5ht: 0.0, w_5ht: 1.0, w_ne: 1.0, bias: 0.0 };
        let mut gate = Gate {
            raw,
            params,
            values,
            signals: Signals::default(),
            hold_steps: cfg.gate_hold_steps,
            since_short: None,
            opt,
        };
        gate.refresh()?;
        Ok(gate)
    }

    /// Reads eq (4)'s parameters out of their raw variables.
    pub fn refresh(&mut self) -> Result<()> {
        let v: Vec<f64> =
            self.raw.iter().map(|r| r.as_tensor().to_scalar::<f32>().map(|x| x as f64)).collect::<Result<_>>()?;
        self.values = GateParams {
            eta_ne: sigmoid(v[0]),
            gamma_ne: sigmoid(v[1]),
            eta_5ht: sigmoid(v[2]),
            gamma_5ht: sigmoid(v[3]),
            w_5ht: v[4],
            w_ne: v[5],
            bias: v[6],
        };
        Ok(())
    }

    /// The variables as eq (17)'s loss takes them.
    pub fn tensors(&self) -> GateTensors<'_> {
        let r = &self.raw;
        GateTensors {
            raw_eta_ne: r[0].as_tensor(),
            raw_gamma_ne: r[1].as_tensor(),
            raw_eta_5ht: r[2].as_tensor(),
            raw_gamma_5ht: r[3].as_tensor(),
            w_5ht: r[4].as_tensor(),
            w_ne: r[5].as_tensor(),
            bias: r[6].as_tensor(),
        }
    }

    /// Signals back to 0.5 at an episode's start.
    pub fn start_episode(&mut self) {
        self.signals = Signals::default();
        self.since_short = None;
    }

    /// Eq (4) with the prior action's Fear, and the ablations' alternatives (`mode`):
    /// (g_PFC, long-term selected?). With a hold (`hold_steps` > 0, learned gate only) the
    /// short-term policy keeps the `hold_steps` steps after eq (4) last chose it; g is returned
    /// as eq (4) gives it.
    pub fn select(&mut self, fear: f64, mode: GateMode, rng: &mut Rng) -> (f64, bool) {
        let (signals, g) = gate_step(&self.values, self.signals, fear);
        self.signals = signals;
        let g = match mode {
            GateMode::Learned => g,
            GateMode::Random => rng.uniform() as f64,
            GateMode::LongOnly => 1.0,
            GateMode::ShortOnly => 0.0,
        };
        let hold = if mode == GateMode::Learned { self.hold_steps } else { 0 };
        let long = held_choice(g > 0.5, self.since_short, hold);
        // The hold counts from eq (4)'s own choices, so a held step does not extend it.
        self.since_short = if g > 0.5 { self.since_short.map(|n| n + 1) } else { Some(0) };
        (g, long)
    }

    /// Sets eq (4)'s bias (the last of `raw`) and reads the parameters out again. `bench agent`
    /// raises it so that every online step it times is a long-term one.
    pub fn set_bias(&mut self, bias: f32) -> Result<()> {
        self.raw[6].set(&Tensor::new(bias, self.raw[6].device())?)?;
        self.refresh()
    }

    /// Eq (17) along `segment`, a window of a stored episode, its signals replayed from 0.5
    /// over `prefix`, the Fear of that episode's rows before the window. None for no window.
    pub fn loss(&self, segment: &[Row], prefix: &[f32], cfg: &GateConfig) -> Result<Option<Tensor>> {
        let seg: Vec<&Row> = segment.iter().collect();
        if seg.is_empty() {
            return Ok(None);
        }
        let start = signals_after(&self.values, prefix.iter().map(|f| *f as f64));
        gate_loss(&self.tensors(), start, &seg, [cfg.gate_w_safe, cfg.gate_w_reward, cfg.gate_w_ne, cfg.gate_w_5ht])
            .map(Some)
    }

    /// Steps the optimiser on `grads` and reads the new parameters out.
    pub fn step(&mut self, grads: &candle_core::backprop::GradStore) -> Result<()> {
        self.opt.step(grads)?;
        self.refresh()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hold_keeps_the_short_term_policy_for_its_steps_after_eq_4_last_chose_it() {
        // No hold: eq (4)'s choice, whenever the short-term policy last acted.
        assert!(held_choice(true, Some(0), 0));
        // Never short in this episode: nothing to hold.
        assert!(held_choice(true, None, 3));
        // Eq (4) chose short on the previous step (0) and 2 steps before it: still held with 3.
        assert!(!held_choice(true, Some(0), 3) && !held_choice(true, Some(2), 3));
        // 3 steps before the previous one: the hold of 3 is over.
        assert!(held_choice(true, Some(3), 3));
        // A hold never turns a short-term choice into a long-term one.
        assert!(!held_choice(false, Some(10), 3));
    }

    #[test]
    fn select_holds_for_exactly_hold_steps_after_a_short_term_choice() {
        let cfg = GateConfig { gate_hold_steps: 2, ..crate::agent::config::AgentConfig::default().gate() };
        let mut rng = Rng::new(1);
        let init = crate::agent::params::InitialWeights::draw(&[], &mut rng, &candle_core::Device::Cpu).unwrap();
        let mut gate = Gate::new(&cfg, init.vb().pp("gate")).unwrap();
        // With the default start (W 4, bias -4/3, eta 0.9, gamma 0.1) Fear 0.9 drives g below
        // 0.5 within a few steps and Fear 0 back above it; record eq (4)'s g and the choice.
        let mut steps = Vec::new();
        for fear in [0.9; 8].into_iter().chain([0.0; 30]) {
            let (g, long) = gate.select(fear, GateMode::Learned, &mut rng);
            steps.push((g > 0.5, long));
        }
        let last_short = steps.iter().rposition(|(eq4, _)| !eq4).expect("eq 4 chose short");
        // The 2 steps after eq (4)'s last short-term choice are held, whatever eq (4) says ...
        assert!(steps[last_short + 1..=last_short + 2].iter().all(|(eq4, long)| *eq4 && !long), "{steps:?}");
        // ... and from the third on, eq (4) decides again.
        assert!(steps[last_short + 3..].iter().all(|(eq4, long)| eq4 == long), "{steps:?}");
        // Without the hold the same Fear gives eq (4)'s choice on every step.
        gate.hold_steps = 0;
        gate.start_episode();
        for fear in [0.9; 8].into_iter().chain([0.0; 30]) {
            let (g, long) = gate.select(fear, GateMode::Learned, &mut rng);
            assert_eq!(g > 0.5, long);
        }
        // Other gate modes never hold.
        gate.hold_steps = 5;
        assert!(!gate.select(0.0, GateMode::ShortOnly, &mut rng).1);
        assert!(gate.select(0.0, GateMode::LongOnly, &mut rng).1);
    }
}
