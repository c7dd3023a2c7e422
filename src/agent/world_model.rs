//! The world model part: the K-member ensemble environment model of eq (2), its state
//! normaliser (fitted once, at the first offline update, then frozen) and its optimiser; the
//! scene imagination of eq (2)-(3) and the model's loss, eq (16).

use super::adam::Adam;
use candle_core::{DType, Result, Tensor, D};

use super::config::WorldModelConfig;
use super::nets::{normal_tensor, sample_tanh_gaussian, vec_of, Actor, EnvModel, Normaliser};
use super::params::{NetSpec, Params, Vb};
use super::{adamw, Imagined, ACTION_DIM};
use crate::agent::buffer::{Batch, ReplayBuffer};
use crate::agent::fear::fear_signal;
use crate::agent::losses::{bce_with_logits, gaussian_nll};
use crate::env::observation::OBS_DIM;
use crate::rng::Rng;

pub struct WorldModel {
    pub model: EnvModel,
    pub params: Params,
    pub normaliser: Normaliser,
    /// Buffer rows the normaliser was fitted on (0: not yet).
    pub fitted_at: usize,
    pub opt: Adam,
}

/// Eq (16)'s two terms for one batch.
pub struct ModelLoss {
    pub nll: Tensor,
    pub bce: Tensor,
}

impl WorldModel {
    /// The networks this part draws.
    pub fn nets(cfg: &WorldModelConfig) -> Vec<NetSpec> {
        vec![EnvModel::spec(cfg.ensemble_size, OBS_DIM, ACTION_DIM, cfg.hidden)]
    }

    /// From `vb` = the root (the model's parameters are `model.*`).
    pub fn new(cfg: &WorldModelConfig, vb: Vb) -> Result<Self> {
        let mut params = Params::default();
        let model = EnvModel::new(&vb.pp("model"), &mut params)?;
        let opt = adamw(params.vars(), cfg.lr_model)?;
        Ok(WorldModel { model, params, normaliser: Normaliser::identity(OBS_DIM), fitted_at: 0, opt })
    }

    /// Fits the normaliser on the buffer's states, once (later calls keep it).
    pub fn fit_normaliser_once(&mut self, buffer: &ReplayBuffer, std_floor: f64) {
        if self.fitted_at == 0 {
            self.normaliser = Normaliser::fit(buffer.states(), OBS_DIM, std_floor as f32);
            self.fitted_at = buffer.len().max(1);
        }
    }

    fn normalise(&self, s: &Tensor) -> Result<Tensor> {
        let (mean, std) = self.normaliser.tensors(s.device())?;
        s.broadcast_sub(&mean)?.broadcast_div(&std)
    }

    /// Eq (2)-(3): `horizon`-step imagination from (s, a_i) for every candidate with all K
    /// members batched, the old policy `actor` acting at the imagined states: per candidate its
    /// Fear (weight `beta` on collision risk), mean p_col and mean sigma.
    pub fn imagine(
        &self,
        s: &[f32],
        candidates: &Tensor,
        actor: &Actor,
        horizon: usize,
        beta: f64,
        noise: bool,
        rng: &mut Rng,
    ) -> Result<Vec<Imagined>> {
        let dev = candidates.device();
        let (k, n, l) = (self.model.net.members, candidates.dim(0)?, horizon);
        let (mean, std) = self.normaliser.tensors(dev)?;
        let z0 = self.normalise(&Tensor::from_slice(s, (1, OBS_DIM), dev)?)?;
        let mut z = z0.unsqueeze(0)?.broadcast_as((k, n, OBS_DIM))?.contiguous()?;
        let mut a = candidates.unsqueeze(0)?.broadcast_as((k, n, ACTION_DIM))?.contiguous()?;
        let mut p_sum = Tensor::zeros((k, n), DType::F32, dev)?;
        let mut sigma_sum = Tensor::zeros((k, n), DType::F32, dev)?;
        for step in 0..l {
            let out = self.model.infer(&z, &a)?;
            let sigma = out.log_std.exp()?;
            p_sum = (p_sum + candle_nn::ops::sigmoid(&out.col_logit)?.squeeze(D::Minus1)?)?;
            // The state deviation in the model's normalised units (sigma_z); state units were
            // tried on the toy task and moved the gate's calibration (docs/learning.md).
            sigma_sum = (sigma_sum + sigma.mean(D::Minus1)?)?;
            z = if noise {
                let eps = normal_tensor(&[k, n, OBS_DIM], rng, dev)?;
                ((z + out.delta)? + (sigma * eps)?)?
            } else {
                (z + out.delta)?
            };
            if step + 1 < l {
                // The old policy acts at the imagined state (back in state units).
                let s_hat = z.broadcast_mul(&std)?.broadcast_add(&mean)?.reshape((k * n, OBS_DIM))?;
                let (mu, ls) = actor.dist_infer(&s_hat)?;
                a = sample_tanh_gaussian(&mu, &ls, rng)?.reshape((k, n, ACTION_DIM))?;
            }
        }
        let norm = (k * l) as f64;
        let p = vec_of(&p_sum.sum(0)?)?;
        let sg = vec_of(&sigma_sum.sum(0)?)?;
        Ok(p.iter()
            .zip(&sg)
            .map(|(p, s)| {
                let (p_col, deviation) = (*p as f64 / norm, *s as f64 / norm);
                Imagined { fear: fear_signal(p_col, deviation, beta), p_col, deviation }
            })
            .collect())
    }

    /// Eq (16) on `b`: every member on the same batch, targets in normalised units.
    pub fn loss(&self, b: &Batch) -> Result<ModelLoss> {
        let dev = &candle_core::Device::Cpu;
        let rows = |v: &[f32], cols: usize| Tensor::from_slice(v, (v.len() / cols, cols), dev);
        let z = self.normalise(&rows(&b.s, OBS_DIM)?)?;
        let z_next = self.normalise(&rows(&b.s_next, OBS_DIM)?)?;
        let net = &self.model.net;
        let out = self.model.forward(&net.spread(&z)?, &net.spread(&rows(&b.a, ACTION_DIM)?)?)?;
        let nll = gaussian_nll(&net.spread(&(z_next - &z)?)?, &out.delta, &out.log_std)?;
        let bce = bce_with_logits(&out.col_logit, &rows(&b.col, 1)?.unsqueeze(0)?)?;
        Ok(ModelLoss { nll, bce })
    }
}
