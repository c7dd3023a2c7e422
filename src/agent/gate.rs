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
    pub opt: Adam,
}

fn logit(p: f64) -> f32 {
    (p / (1.0 - p)).ln() as f32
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
        let mut gate = Gate { raw, params, values, signals: Signals::default(), opt };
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
    }

    /// Eq (4) with the prior action's Fear, and the ablations' alternatives (`mode`):
    /// (g_PFC, long-term selected?).
    pub fn select(&mut self, fear: f64, mode: GateMode, rng: &mut Rng) -> (f64, bool) {
        let (signals, g) = gate_step(&self.values, self.signals, fear);
        self.signals = signals;
        let g = match mode {
            GateMode::Learned => g,
            GateMode::Random => rng.uniform() as f64,
            GateMode::LongOnly => 1.0,
            GateMode::ShortOnly => 0.0,
        };
        (g, g > 0.5)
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
