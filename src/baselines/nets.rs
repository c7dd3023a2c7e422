//! The baselines' networks in candle, built on `nets::EnsembleMlp` (brainsad's seeded
//! initialisation, so a seed fixes the weights):
//! - [`GaussianPolicy`]: a Gaussian policy with two squashings: SAC's tanh-Gaussian
//!   (a = tanh(u), u ~ N(mu, sigma)) and FNI-RL's tanh-mean Gaussian (a = tanh(mu) + sigma eps,
//!   clipped to the action box when executed); reparameterised samples so losses reach the
//!   parameters through the action.
//! - [`WorldModel`]: FNI-RL's K-member Gaussian ensemble over the normalised state: a shared
//!   trunk, a residual mean head, a log-variance head soft-clamped between learnable bounds,
//!   and a violation-logit head; every member at once, or one member for a whole batch.

use candle_core::{Device, Result, Tensor, Var, D};

use crate::agent::nets::{relu_layers, Critics, EnsembleMlp, Params};
use crate::agent::params::{InitialWeights, NetSpec};
use crate::rng::Rng;

/// One network of `members` MLPs with layer sizes `sizes`, its first weights drawn now from
/// `rng` the way the agent draws its own (`InitialWeights::draw`), recorded in `p` as `name.l0...`.
pub fn ensemble_mlp(
    p: &mut Params,
    name: &'static str,
    members: usize,
    sizes: &[usize],
    rng: &mut Rng,
    dev: &Device,
) -> Result<EnsembleMlp> {
    let init = InitialWeights::draw(&[NetSpec { name, members, sizes: sizes.to_vec() }], rng, dev)?;
    EnsembleMlp::new(&init.vb().pp(name), p)
}

/// `n` critics (s, a) -> Q with two hidden layers of `hidden`, drawn now (see [`ensemble_mlp`]).
#[allow(clippy::too_many_arguments)]
pub fn critics(
    p: &mut Params,
    name: &'static str,
    n: usize,
    s: usize,
    a: usize,
    hidden: usize,
    rng: &mut Rng,
    dev: &Device,
) -> Result<Critics> {
    Ok(Critics { net: ensemble_mlp(p, name, n, &[s + a, hidden, hidden, 1], rng, dev)? })
}

/// Back-to-back rows of `cols` numbers as a [rows, cols] tensor on the CPU.
pub fn rows(v: &[f32], cols: usize) -> Result<Tensor> {
    Tensor::from_slice(v, (v.len() / cols, cols), &Device::Cpu)
}

/// softplus(x) = max(x, 0) + log(1 + exp(-|x|)), stable for large |x|.
pub fn softplus(x: &Tensor) -> Result<Tensor> {
    x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?
}

/// How the Gaussian's sample becomes an action.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Squash {
    /// SAC: a = tanh(mu + sigma eps); log pi carries the tanh Jacobian.
    Sample,
    /// FNI-RL: a = tanh(mu) + sigma eps (no log-probability is used).
    Mean,
}

pub struct GaussianPolicy {
    pub net: EnsembleMlp,
    pub action_dim: usize,
    pub squash: Squash,
    /// log sigma = clamp(raw_scale * raw, log_std_min, log_std_max); FNI-RL's raw output is a
    /// log-variance (raw_scale 0.5).
    pub raw_scale: f64,
    pub log_std_min: f64,
    pub log_std_max: f64,
}

/// A reparameterised sample: the action [B, A] and, for [`Squash::Sample`], log pi(a|s) [B].
pub struct Sampled {
    pub action: Tensor,
    pub log_prob: Option<Tensor>,
}

impl GaussianPolicy {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        p: &mut Params,
        name: &'static str,
        s: usize,
        a: usize,
        hidden: usize,
        squash: Squash,
        raw_scale: f64,
        bounds: (f64, f64),
        rng: &mut Rng,
        dev: &Device,
    ) -> Result<Self> {
        let net = ensemble_mlp(p, name, 1, &[s, hidden, hidden, 2 * a], rng, dev)?;
        Ok(GaussianPolicy { net, action_dim: a, squash, raw_scale, log_std_min: bounds.0, log_std_max: bounds.1 })
    }
    /// Sets the output layer to weights 0, mean bias 0 and raw log-scale bias `raw_bias`: at
    /// every state the mean action is 0 (as Brain-SAD's short-term actor starts) and the std
    /// exp(raw_scale * raw_bias), so the untrained policy holds its course instead of steering
    /// with a random constant bias per state.
    pub fn start_centred(&self, raw_bias: f32) -> Result<()> {
        let last = self.net.layers.last().expect("three layers");
        last.w.set(&last.w.as_tensor().zeros_like()?)?;
        let a = self.action_dim;
        let bias: Vec<f32> = (0..2 * a).map(|i| if i < a { 0.0 } else { raw_bias }).collect();
        last.b.set(&Tensor::from_vec(bias, last.b.as_tensor().dims(), last.b.as_tensor().device())?)?;
        Ok(())
    }
    /// s [B, S] -> (mu, log sigma), each [B, A].
    pub fn dist(&self, s: &Tensor) -> Result<(Tensor, Tensor)> {
        let out = self.net.forward(&s.unsqueeze(0)?)?.squeeze(0)?;
        let a = self.action_dim;
        let log_std = (out.narrow(D::Minus1, a, a)? * self.raw_scale)?.clamp(self.log_std_min, self.log_std_max)?;
        Ok((out.narrow(D::Minus1, 0, a)?, log_std))
    }
    /// The deterministic action: tanh(mu).
    pub fn mean_action(&self, s: &Tensor) -> Result<Tensor> {
        self.dist(s)?.0.tanh()
    }
    /// A sample with the noise `eps` [B, A] (standard normal), differentiable in the policy's
    /// parameters.
    pub fn rsample(&self, s: &Tensor, eps: &Tensor) -> Result<Sampled> {
        let (mu, log_std) = self.dist(s)?;
        let noise = (log_std.exp()? * eps)?;
        match self.squash {
            Squash::Mean => Ok(Sampled { action: (mu.tanh()? + noise)?, log_prob: None }),
            Squash::Sample => {
                let u = (&mu + noise)?;
                // log N(u; mu, sigma) = -eps^2 / 2 - log sigma - log(2 pi) / 2, and
                // log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)) (exact, no 1e-6 fudge).
                let log_n = ((eps.sqr()? * -0.5)? - &log_std)?.affine(1.0, -0.5 * (2.0 * std::f64::consts::PI).ln())?;
                let log_jac = ((softplus(&(&u * -2.0)?)? + &u)?.affine(-2.0, 2.0 * 2f64.ln()))?;
                let log_prob = (log_n - log_jac)?.sum(D::Minus1)?;
                Ok(Sampled { action: u.tanh()?, log_prob: Some(log_prob) })
            }
        }
    }
}

/// One evaluation of the world model: normalised-state delta mean and log-variance [.., S],
/// violation logit [.., 1].
pub struct ModelOut {
    pub delta: Tensor,
    pub log_var: Tensor,
    pub violation_logit: Tensor,
}

/// FNI-RL's ensemble world model (facts: K = 5, trunk 2 x 256, heads of one hidden layer,
/// log-variance soft-clamped between learnable bounds via softplus).
pub struct WorldModel {
    pub members: usize,
    pub state_dim: usize,
    pub trunk: EnsembleMlp,
    pub mean_head: EnsembleMlp,
    pub log_var_head: EnsembleMlp,
    pub violation_head: EnsembleMlp,
    /// Learnable bounds of the log-variance, [1, 1, S]; start at 0.5 and -10 (PETS' values).
    pub max_log_var: Var,
    pub min_log_var: Var,
}

/// x [1 or M, B, in] through member `m` of `mlp` only (layer weights narrowed to it).
fn member_forward(mlp: &EnsembleMlp, m: usize, x: &Tensor) -> Result<Tensor> {
    relu_layers(x, &mlp.weights(|t| t.narrow(0, m, 1))?)
}

impl WorldModel {
    pub fn new(
        p: &mut Params,
        k: usize,
        s: usize,
        a: usize,
        hidden: usize,
        rng: &mut Rng,
        dev: &Device,
    ) -> Result<Self> {
        let trunk = ensemble_mlp(p, "world.trunk", k, &[s + a, hidden, hidden], rng, dev)?;
        let mean_head = ensemble_mlp(p, "world.mean", k, &[hidden, hidden, s], rng, dev)?;
        let log_var_head = ensemble_mlp(p, "world.log_var", k, &[hidden, hidden, s], rng, dev)?;
        let violation_head = ensemble_mlp(p, "world.violation", k, &[hidden, 1], rng, dev)?;
        let max_log_var = Var::from_tensor(&Tensor::full(0.5f32, (1, 1, s), dev)?)?;
        let min_log_var = Var::from_tensor(&Tensor::full(-10f32, (1, 1, s), dev)?)?;
        p.named.push(("world.max_log_var".into(), max_log_var.clone()));
        p.named.push(("world.min_log_var".into(), min_log_var.clone()));
        Ok(WorldModel {
            members: k,
            state_dim: s,
            trunk,
            mean_head,
            log_var_head,
            violation_head,
            max_log_var,
            min_log_var,
        })
    }

    fn heads(&self, h: &Tensor, member: Option<usize>) -> Result<ModelOut> {
        let run = |mlp: &EnsembleMlp| match member {
            Some(m) => member_forward(mlp, m, h),
            None => mlp.forward(h),
        };
        let log_var =
            bound_log_var(&run(&self.log_var_head)?, self.max_log_var.as_tensor(), self.min_log_var.as_tensor())?;
        Ok(ModelOut { delta: run(&self.mean_head)?, log_var, violation_logit: run(&self.violation_head)? })
    }

    /// Every member: z [K, B, S], a [K, B, A].
    pub fn forward(&self, z: &Tensor, a: &Tensor) -> Result<ModelOut> {
        let h = self.trunk.forward(&Tensor::cat(&[z, a], D::Minus1)?)?.relu()?;
        self.heads(&h, None)
    }

    /// Every member with its weights copied out of the graph, for rollouts between two fits
    /// ([`FrozenMember`]).
    pub fn frozen_members(&self) -> Result<Vec<FrozenMember>> {
        // `force_contiguous` copies the view alone (`copy` would clone every member's storage).
        let copy = |t: &Tensor| t.force_contiguous().map(|t| t.detach());
        let member = |mlp: &EnsembleMlp, m: usize| mlp.weights(|t| copy(&t.narrow(0, m, 1)?));
        (0..self.members)
            .map(|m| {
                Ok(FrozenMember {
                    trunk: member(&self.trunk, m)?,
                    mean_head: member(&self.mean_head, m)?,
                    log_var_head: member(&self.log_var_head, m)?,
                    violation_head: member(&self.violation_head, m)?,
                    max_log_var: copy(self.max_log_var.as_tensor())?,
                    min_log_var: copy(self.min_log_var.as_tensor())?,
                })
            })
            .collect()
    }

    /// Member `m` alone for the whole batch: z [B, S], a [B, A] -> outputs [B, ..].
    pub fn forward_member(&self, m: usize, z: &Tensor, a: &Tensor) -> Result<ModelOut> {
        let x = Tensor::cat(&[z, a], D::Minus1)?.unsqueeze(0)?;
        let h = member_forward(&self.trunk, m, &x)?.relu()?;
        let out = self.heads(&h, Some(m))?;
        Ok(ModelOut {
            delta: out.delta.squeeze(0)?,
            log_var: out.log_var.squeeze(0)?,
            violation_logit: out.violation_logit.squeeze(0)?,
        })
    }
}

/// One member of a [`WorldModel`] with its weights copied out of the graph (detached, each
/// layer's slice contiguous). FNI-RL's rollouts between two fits go through it: the model is
/// frozen there, so a backward pass through a rollout computes the input gradients the actors
/// need and no weight gradients, and no call narrows the ensemble's weights (whose backward
/// writes a zero gradient of every member's weights). Its outputs equal
/// [`WorldModel::forward_member`]'s (the same shapes and kernels).
pub struct FrozenMember {
    trunk: Vec<(Tensor, Tensor)>,
    mean_head: Vec<(Tensor, Tensor)>,
    log_var_head: Vec<(Tensor, Tensor)>,
    violation_head: Vec<(Tensor, Tensor)>,
    max_log_var: Tensor,
    min_log_var: Tensor,
}

/// The log-variance head's raw output softly bounded between the learned `lo` and `hi`:
/// hi - softplus(hi - raw), then lo + softplus(that - lo).
fn bound_log_var(raw: &Tensor, hi: &Tensor, lo: &Tensor) -> Result<Tensor> {
    let log_var = hi.broadcast_sub(&softplus(&hi.broadcast_sub(raw)?)?)?;
    lo.broadcast_add(&softplus(&log_var.broadcast_sub(lo)?)?)
}

impl FrozenMember {
    /// z [B, S], a [B, A] -> outputs [B, ..], as [`WorldModel::forward_member`].
    pub fn forward(&self, z: &Tensor, a: &Tensor) -> Result<ModelOut> {
        let x = Tensor::cat(&[z, a], D::Minus1)?.unsqueeze(0)?;
        let h = relu_layers(&x, &self.trunk)?.relu()?;
        let log_var = bound_log_var(&relu_layers(&h, &self.log_var_head)?, &self.max_log_var, &self.min_log_var)?;
        Ok(ModelOut {
            delta: relu_layers(&h, &self.mean_head)?.squeeze(0)?,
            log_var: log_var.squeeze(0)?,
            violation_logit: relu_layers(&h, &self.violation_head)?.squeeze(0)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::DType;

    #[test]
    fn the_tanh_gaussian_log_prob_matches_the_closed_form() {
        // A zero network: mu 0, log sigma 0. eps 0.5: u = 0.5, a = tanh 0.5 = 0.462117;
        // log N = -0.125 - 0.918939 = -1.043939; log(1 - a^2) = log 0.786448 = -0.240229;
        // log pi = -0.803710 per dimension, -1.607420 for two.
        let dev = Device::Cpu;
        let mut p = Params::default();
        let pol = GaussianPolicy::new(&mut p, "pi", 3, 2, 4, Squash::Sample, 1.0, (-20.0, 2.0), &mut Rng::new(1), &dev)
            .unwrap();
        for (_, v) in &p.named {
            v.set(&v.as_tensor().zeros_like().unwrap()).unwrap();
        }
        let s = Tensor::zeros((1, 3), DType::F32, &dev).unwrap();
        let eps = Tensor::new(&[[0.5f32, 0.5]], &dev).unwrap();
        let out = pol.rsample(&s, &eps).unwrap();
        let a = out.action.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let lp = out.log_prob.unwrap().to_vec1::<f32>().unwrap();
        assert!((a[0] - 0.462_117).abs() < 1e-5 && (lp[0] + 1.607_42).abs() < 1e-4, "{a:?} {lp:?}");
        // FNI-RL's squashing: tanh(0) + e^0 * 0.5 = 0.5, no log-probability.
        let fni = GaussianPolicy { squash: Squash::Mean, ..pol };
        let out = fni.rsample(&s, &eps).unwrap();
        assert_eq!(out.action.flatten_all().unwrap().to_vec1::<f32>().unwrap(), [0.5, 0.5]);
        assert!(out.log_prob.is_none());
    }

    #[test]
    fn the_log_variance_stays_between_its_bounds_and_one_member_is_that_member() {
        let dev = Device::Cpu;
        let mut p = Params::default();
        let m = WorldModel::new(&mut p, 3, 4, 2, 8, &mut Rng::new(2), &dev).unwrap();
        let z = Tensor::from_vec(
            Rng::new(3).normals(3 * 5 * 4).iter().map(|x| x * 50.0).collect::<Vec<_>>(),
            (3, 5, 4),
            &dev,
        )
        .unwrap();
        let a = Tensor::from_vec(Rng::new(4).normals(3 * 5 * 2), (3, 5, 2), &dev).unwrap();
        let all = m.forward(&z, &a).unwrap();
        let lv = all.log_var.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert!(lv.iter().all(|v| *v > -10.0 && *v < 0.5), "{lv:?}");
        // Member 1 alone on member 1's inputs gives member 1's rows of the batched pass.
        let one = m.forward_member(1, &z.get(1).unwrap(), &a.get(1).unwrap()).unwrap();
        let diff = (one.delta - all.delta.get(1).unwrap())
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert!(diff < 1e-4, "{diff}");
    }

    #[test]
    fn a_frozen_member_is_that_member_without_weight_gradients() {
        let dev = Device::Cpu;
        let mut p = Params::default();
        let m = WorldModel::new(&mut p, 3, 4, 2, 8, &mut Rng::new(2), &dev).unwrap();
        let z = Tensor::from_vec(Rng::new(3).normals(5 * 4), (5, 4), &dev).unwrap();
        let a = Var::from_tensor(&Tensor::from_vec(Rng::new(4).normals(5 * 2), (5, 2), &dev).unwrap()).unwrap();
        let frozen = m.frozen_members().unwrap();
        assert_eq!(frozen.len(), 3);
        let (live, cold) =
            (m.forward_member(2, &z, a.as_tensor()).unwrap(), frozen[2].forward(&z, a.as_tensor()).unwrap());
        // The same numbers, bit for bit: the same shapes through the same kernels.
        for (x, y) in [(&live.delta, &cold.delta), (&live.log_var, &cold.log_var)] {
            assert_eq!(
                x.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                y.flatten_all().unwrap().to_vec1::<f32>().unwrap()
            );
        }
        assert_eq!(
            live.violation_logit.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            cold.violation_logit.flatten_all().unwrap().to_vec1::<f32>().unwrap()
        );
        // A loss through the frozen member reaches the input (the actions), not the weights.
        let g = cold.delta.sum_all().unwrap().backward().unwrap();
        assert!(g.get(a.as_tensor()).is_some());
        assert!(p.vars().iter().all(|v| g.get(v.as_tensor()).is_none()));
        // The live member's loss reaches its weights.
        let g = live.delta.sum_all().unwrap().backward().unwrap();
        assert!(p.vars().iter().any(|v| g.get(v.as_tensor()).is_some()));
        // The copy holds its own values: zeroing the live weights leaves it as it was.
        for v in p.vars() {
            v.set(&v.as_tensor().zeros_like().unwrap()).unwrap();
        }
        let after = frozen[2].forward(&z, a.as_tensor()).unwrap();
        assert_eq!(
            after.delta.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            cold.delta.flatten_all().unwrap().to_vec1::<f32>().unwrap()
        );
    }
}
