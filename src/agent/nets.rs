//! The networks of Brain-SAD in candle, one struct per block, each built from a prefixed view
//! of the seeded initial weights (`super::params::Vb`, so a seed fixes the weights) with its
//! shape read from them; each block's `spec` states its architecture once:
//! - [`EnsembleMlp`]: M independent MLPs evaluated as one batched matmul per layer over the
//!   members (weights [M, in, out]); every network below is one, M = 1 for single networks.
//! - [`EnvModel`] (eq 2): K members, (s, a) -> next-state delta mean, log std, collision logit,
//!   in state units normalised by the buffer's statistics.
//! - [`Actor`]: the long-term tanh-Gaussian policy. [`ShortActor`]: the short-term
//!   deterministic tanh policy. [`Critics`]: N_q Q-networks over (s, a).

use candle_core::{CpuStorage, DType, Device, InplaceOp2, Layout, Result, Tensor, Var, D};

use super::kernels::bias_relu::{bias_relu, BiasReluInPlace};
use super::kernels::matmul::matmul;
use super::kernels::operand::{operand, operand_mut};
use super::kernels::shared_state;
pub use super::params::Params;
use super::params::{NetSpec, Vb};
use crate::rng::Rng;

/// One layer of M independent linear maps: x [M, B, in] -> x W + b, W [M, in, out], b [M, 1, out].
pub struct EnsembleLinear {
    pub w: Var,
    pub b: Var,
}

impl EnsembleLinear {
    /// `weight` and `bias` of `vb`, recorded in `p`.
    pub fn new(vb: &Vb, p: &mut Params) -> Result<Self> {
        Ok(EnsembleLinear { w: vb.var("weight", p)?, b: vb.var("bias", p)? })
    }
    /// x W + b, then max(., 0) when `relu`: [`layer`] on this layer's weights.
    pub fn forward(&self, x: &Tensor, relu: bool) -> Result<Tensor> {
        layer(x, self.w.as_tensor(), self.b.as_tensor(), relu)
    }
}

/// One layer of a graph-recording forward: x W + b, then max(., 0) when `relu` (one graph node
/// for the bias and the ReLU, [`bias_relu`]: candle's `broadcast_add` and `relu`, bit for bit,
/// with a cheaper backward; the product by [`matmul`], whose backward skips the gradient of
/// data and of detached weights).
fn layer(x: &Tensor, w: &Tensor, b: &Tensor, relu: bool) -> Result<Tensor> {
    bias_relu(&matmul(x, w)?, b, relu)
}

/// x through the layers `(W, b)` in order, a ReLU after each but the last: the one layer loop
/// of every forward that records a graph, whichever weights it is given (an ensemble's own,
/// [`EnsembleMlp::forward`]; held fixed, [`EnsembleMlp::forward_fixed`]; one member's, or a
/// frozen copy's, in the baselines).
pub fn relu_layers(x: &Tensor, layers: &[(Tensor, Tensor)]) -> Result<Tensor> {
    let mut h = x.clone();
    for (i, (w, b)) in layers.iter().enumerate() {
        h = layer(&h, w, b, i + 1 < layers.len())?;
    }
    Ok(h)
}

/// M MLPs with ReLU hidden layers, evaluated together.
pub struct EnsembleMlp {
    pub members: usize,
    pub layers: Vec<EnsembleLinear>,
}

impl EnsembleMlp {
    /// The layers `l0`, `l1`, ... of `vb`, recorded in `p`.
    pub fn new(vb: &Vb, p: &mut Params) -> Result<Self> {
        let mut layers = Vec::new();
        while vb.contains(&format!("l{}.weight", layers.len())) {
            layers.push(EnsembleLinear::new(&vb.pp(&format!("l{}", layers.len())), p)?);
        }
        let first = layers
            .first()
            .ok_or_else(|| candle_core::Error::Msg(format!("no layers drawn for '{}'", vb.path("l0"))))?;
        Ok(EnsembleMlp { members: first.w.dims()[0], layers })
    }
    /// Input and output widths.
    pub fn widths(&self) -> (usize, usize) {
        (self.layers[0].w.dims()[1], self.layers[self.layers.len() - 1].w.dims()[2])
    }
    /// Every layer's (W, b), each as `read` gives it (the weights themselves, detached, or one
    /// member's narrowed view), for [`relu_layers`].
    pub fn weights(&self, read: impl Fn(&Tensor) -> Result<Tensor>) -> Result<Vec<(Tensor, Tensor)>> {
        self.layers.iter().map(|l| Ok((read(l.w.as_tensor())?, read(l.b.as_tensor())?))).collect()
    }
    /// x [M, B, in] -> [M, B, out].
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        relu_layers(x, &self.weights(|t| Ok(t.clone()))?)
    }
    /// [`EnsembleMlp::forward`] as a fixed function of x: the same values, gradients for x
    /// alone (none computed for the weights, which a loss that only moves x would discard).
    pub fn forward_fixed(&self, x: &Tensor) -> Result<Tensor> {
        relu_layers(x, &self.weights(|t| Ok(t.detach()))?)
    }
    /// [`EnsembleMlp::forward`] without a gradient, for the values alone (the online step's
    /// imagination, candidates and critics, the offline update's targets): the same matmuls,
    /// each output's bias and ReLU added in place in one pass instead of two new tensors, and
    /// no backprop graph recorded. The values are forward's, bit for bit.
    pub fn infer(&self, x: &Tensor) -> Result<Tensor> {
        self.infer_from(0, x.detach())
    }
    /// [`EnsembleMlp::infer`] from layer `first` on, `h` being the output of the layer before.
    fn infer_from(&self, first: usize, mut h: Tensor) -> Result<Tensor> {
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate().skip(first) {
            h = matmul(&h, &l.w.as_tensor().detach())?;
            h.inplace_op2(&l.b.as_tensor().detach(), &BiasReluInPlace { relu: i < last })?;
        }
        Ok(h)
    }
    /// Broadcasts x [B, in] to every member: [M, B, in].
    pub fn spread(&self, x: &Tensor) -> Result<Tensor> {
        let (b, d) = x.dims2()?;
        x.unsqueeze(0)?.broadcast_as((self.members, b, d))?.contiguous()
    }
    /// Sets these weights to `src`'s.
    pub fn copy_from(&self, src: &EnsembleMlp) -> Result<()> {
        self.polyak(src, 1.0)
    }
    /// target <- (1 - tau) target + tau src, in place (the values of
    /// `(target * (1 - tau)) + (src * tau)` in candle's f32 ops, bit for bit).
    pub fn polyak(&self, src: &EnsembleMlp, tau: f64) -> Result<()> {
        let mix = Polyak { keep: (1.0 - tau) as f32, take: tau as f32 };
        for (t, s) in self.layers.iter().zip(&src.layers) {
            for (tv, sv) in [(&t.w, &s.w), (&t.b, &s.b)] {
                tv.as_tensor().inplace_op2(&sv.as_tensor().detach(), &mix)?;
            }
        }
        Ok(())
    }
}

/// target = (target * keep + 0) + (src * take + 0), in place (`tensor * x` is `affine(x, 0)`).
struct Polyak {
    keep: f32,
    take: f32,
}

impl InplaceOp2 for Polyak {
    fn name(&self) -> &'static str {
        "polyak"
    }

    fn cpu_fwd(&self, t: &mut CpuStorage, tl: &Layout, s: &CpuStorage, sl: &Layout) -> Result<()> {
        let (t, s) = (operand_mut(self.name(), t, tl)?, operand(self.name(), s, sl)?);
        if t.len() != s.len() {
            candle_core::bail!("polyak: {:?} towards {:?}", tl.dims(), sl.dims());
        }
        for (t, s) in t.iter_mut().zip(s) {
            *t = (*t * self.keep + 0.0) + (*s * self.take + 0.0);
        }
        Ok(())
    }
}

/// Per-dimension state statistics fitted from the buffer; the model works in z = (s - m) / sd.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Normaliser {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

impl Normaliser {
    pub fn identity(dim: usize) -> Self {
        Normaliser { mean: vec![0.0; dim], std: vec![1.0; dim] }
    }
    /// Mean and std (floored at `floor`) over rows.
    pub fn fit<'a>(rows: impl Iterator<Item = &'a [f32]>, dim: usize, floor: f32) -> Self {
        let (mut n, mut sum, mut sq) = (0f64, vec![0f64; dim], vec![0f64; dim]);
        for r in rows {
            n += 1.0;
            for i in 0..dim {
                sum[i] += r[i] as f64;
                sq[i] += (r[i] as f64).powi(2);
            }
        }
        if n < 2.0 {
            return Self::identity(dim);
        }
        let mean: Vec<f32> = sum.iter().map(|s| (s / n) as f32).collect();
        let std = sq
            .iter()
            .zip(&mean)
            .map(|(q, m)| ((q / n - (*m as f64).powi(2)).max(0.0).sqrt()) as f32)
            .map(|sd| sd.max(floor))
            .collect();
        Normaliser { mean, std }
    }
    pub fn tensors(&self, dev: &Device) -> Result<(Tensor, Tensor)> {
        let d = self.mean.len();
        Ok((Tensor::from_slice(&self.mean, (1, d), dev)?, Tensor::from_slice(&self.std, (1, d), dev)?))
    }
}

/// The ensemble environment model of eq (2).
pub struct EnvModel {
    pub net: EnsembleMlp,
    pub state_dim: usize,
}

/// One model evaluation: shapes [K, B, S], [K, B, S], [K, B, 1].
pub struct ModelOut {
    pub delta: Tensor,
    pub log_std: Tensor,
    pub col_logit: Tensor,
}

/// log std of the model lies in (MODEL_LOG_STD_MIN, MODEL_LOG_STD_MIN + MODEL_LOG_STD_SPAN).
pub const MODEL_LOG_STD_MIN: f64 = -5.0;
pub const MODEL_LOG_STD_SPAN: f64 = 7.0;

impl EnvModel {
    /// K members: (s, a) -> (delta mean, log std, collision logit).
    pub fn spec(k: usize, s: usize, a: usize, hidden: usize) -> NetSpec {
        NetSpec { name: "model", members: k, sizes: vec![s + a, hidden, hidden, 2 * s + 1] }
    }
    pub fn new(vb: &Vb, p: &mut Params) -> Result<Self> {
        let net = EnsembleMlp::new(vb, p)?;
        let state_dim = (net.widths().1 - 1) / 2;
        Ok(EnvModel { net, state_dim })
    }
    /// z [K, B, S] (normalised state), a [K, B, A].
    pub fn forward(&self, z: &Tensor, a: &Tensor) -> Result<ModelOut> {
        self.heads(self.net.forward(&Tensor::cat(&[z, a], D::Minus1)?)?)
    }
    /// [`EnvModel::forward`] without a gradient (imagination).
    pub fn infer(&self, z: &Tensor, a: &Tensor) -> Result<ModelOut> {
        self.heads(self.net.infer(&Tensor::cat(&[z, a], D::Minus1)?)?)
    }
    /// The network's output [K, B, 2S + 1] split into its three heads.
    fn heads(&self, out: Tensor) -> Result<ModelOut> {
        let s = self.state_dim;
        let raw_std = out.narrow(D::Minus1, s, s)?;
        Ok(ModelOut {
            delta: out.narrow(D::Minus1, 0, s)?,
            log_std: ((candle_nn::ops::sigmoid(&raw_std)? * MODEL_LOG_STD_SPAN)? + MODEL_LOG_STD_MIN)?,
            col_logit: out.narrow(D::Minus1, 2 * s, 1)?,
        })
    }
}

/// log std of the long-term actor lies in (log_std_min, ACTOR_LOG_STD_MAX), reached by a
/// sigmoid of the network's raw output (a soft bound: unlike a clamp, its gradient never
/// vanishes, so a std pushed to the floor can come back).
pub const ACTOR_LOG_STD_MAX: f64 = 1.0;
/// Beyond +-ACTOR_MEAN_MAX the pre-tanh mean pays a quadratic penalty in the M-step
/// ([`mean_penalty`]), so the policy cannot saturate tanh so far that all candidates coincide
/// and the posterior weights can no longer move it (tanh(2) = 0.96).
pub const ACTOR_MEAN_MAX: f64 = 2.0;

/// sum over dims of max(|mu| - ACTOR_MEAN_MAX, 0)^2, mean over rows.
pub fn mean_penalty(mu: &Tensor) -> Result<Tensor> {
    (mu.abs()? - ACTOR_MEAN_MAX)?.relu()?.sqr()?.sum(D::Minus1)?.mean_all()
}

/// The long-term tanh-Gaussian policy: a = tanh(u), u ~ N(mu(s), sigma(s)^2).
pub struct Actor {
    pub net: EnsembleMlp,
    pub action_dim: usize,
    pub log_std_min: f64,
}

impl Actor {
    /// s -> (mu, raw log std).
    pub fn spec(name: &'static str, s: usize, a: usize, hidden: usize) -> NetSpec {
        NetSpec { name, members: 1, sizes: vec![s, hidden, hidden, 2 * a] }
    }
    pub fn new(vb: &Vb, p: &mut Params, log_std_min: f64) -> Result<Self> {
        let net = EnsembleMlp::new(vb, p)?;
        let action_dim = net.widths().1 / 2;
        Ok(Actor { net, action_dim, log_std_min })
    }
    /// s [B, S] (or [1, B, S] already spread) -> (mu, log_std), each [B, A].
    pub fn dist(&self, s: &Tensor) -> Result<(Tensor, Tensor)> {
        let x = if s.rank() == 2 { s.unsqueeze(0)? } else { s.clone() };
        self.split(self.net.forward(&x)?.squeeze(0)?)
    }
    /// [`Actor::dist`] without a gradient (sampling actions).
    pub fn dist_infer(&self, s: &Tensor) -> Result<(Tensor, Tensor)> {
        let x = if s.rank() == 2 { s.unsqueeze(0)? } else { s.clone() };
        self.split(self.net.infer(&x)?.squeeze(0)?)
    }
    /// The network's output [B, 2A] as (mu, log_std).
    fn split(&self, out: Tensor) -> Result<(Tensor, Tensor)> {
        let a = self.action_dim;
        let log_std = soft_bound(&out.narrow(D::Minus1, a, a)?, self.log_std_min, ACTOR_LOG_STD_MAX)?;
        Ok((out.narrow(D::Minus1, 0, a)?, log_std))
    }
}

/// lo + (hi - lo) sigmoid(x): x mapped smoothly into (lo, hi).
pub fn soft_bound(x: &Tensor, lo: f64, hi: f64) -> Result<Tensor> {
    candle_nn::ops::sigmoid(x)?.affine(hi - lo, lo)
}

/// log N(u; mu, sigma) - log(1 - tanh(u)^2), summed over the action dims: [.., A] -> [..].
/// `a` are squashed actions; u = atanh(clip(a, +-0.999)).
pub fn tanh_gaussian_log_prob(mu: &Tensor, log_std: &Tensor, a: &Tensor) -> Result<Tensor> {
    let ac = a.clamp(-0.999f32, 0.999f32)?;
    let u = ((((&ac + 1.0)? / (1.0 - &ac)?)?.log()?) * 0.5)?;
    let z = u.broadcast_sub(mu)?.broadcast_div(&log_std.exp()?)?;
    let log_n = ((z.sqr()? * -0.5)?.broadcast_sub(log_std)? - 0.5 * (2.0 * std::f64::consts::PI).ln())?;
    let jac = ((1.0 - ac.sqr()?)? + 1e-6)?.log()?;
    (log_n - jac)?.sum(D::Minus1)
}

/// KL(p || q) of diagonal Gaussians (= of their tanh images), summed over the last dim.
pub fn gaussian_kl(mu_p: &Tensor, ls_p: &Tensor, mu_q: &Tensor, ls_q: &Tensor) -> Result<Tensor> {
    let var_p = (ls_p * 2.0)?.exp()?;
    let var_q = (ls_q * 2.0)?.exp()?;
    let term = ((var_p + (mu_p - mu_q)?.sqr()?)? / (var_q * 2.0)?)?;
    ((ls_q - ls_p)? + term)?.affine(1.0, -0.5)?.sum(D::Minus1)
}

/// The short-term deterministic policy: a = tanh(net(s)). Its output layer starts at zero, so
/// the untrained policy holds its course and speed (a = 0) and its braking comes from the
/// dynamic bound (eq 15): a random start gives every state a constant steer, which on a long
/// wait behind an obstacle drives the car off the road.
pub struct ShortActor {
    pub net: EnsembleMlp,
}

impl ShortActor {
    pub fn spec(s: usize, a: usize, hidden: usize) -> NetSpec {
        NetSpec { name: "short_actor", members: 1, sizes: vec![s, hidden, hidden, a] }
    }
    pub fn new(vb: &Vb, p: &mut Params) -> Result<Self> {
        let net = EnsembleMlp::new(vb, p)?;
        let last = net.layers.last().expect("three layers");
        for v in [&last.w, &last.b] {
            v.set(&v.as_tensor().zeros_like()?)?;
        }
        Ok(ShortActor { net })
    }
    /// s [B, S] -> a [B, A].
    pub fn forward(&self, s: &Tensor) -> Result<Tensor> {
        self.net.forward(&s.unsqueeze(0)?)?.squeeze(0)?.tanh()
    }
    /// [`ShortActor::forward`] without a gradient.
    pub fn infer(&self, s: &Tensor) -> Result<Tensor> {
        self.net.infer(&s.unsqueeze(0)?)?.squeeze(0)?.tanh()
    }
}

/// N_q critics over (s, a).
pub struct Critics {
    pub net: EnsembleMlp,
}

impl Critics {
    /// N_q members: (s, a) -> Q.
    pub fn spec(name: &'static str, n: usize, s: usize, a: usize, hidden: usize) -> NetSpec {
        NetSpec { name, members: n, sizes: vec![s + a, hidden, hidden, 1] }
    }
    pub fn new(vb: &Vb, p: &mut Params) -> Result<Self> {
        Ok(Critics { net: EnsembleMlp::new(vb, p)? })
    }
    /// s [B, S], a [B, A] -> [N_q, B].
    pub fn q(&self, s: &Tensor, a: &Tensor) -> Result<Tensor> {
        let x = self.net.spread(&Tensor::cat(&[s, a], D::Minus1)?)?;
        self.net.forward(&x)?.squeeze(D::Minus1)
    }
    /// The ensemble mean, [B].
    pub fn mean_q(&self, s: &Tensor, a: &Tensor) -> Result<Tensor> {
        self.q(s, a)?.mean(0)
    }
    /// [`Critics::q`] with the critics held fixed: the same values, differentiable in `s` and
    /// `a` only, for an actor's loss through the critics (eq (19)'s short-term actor term, the
    /// baselines' actors), whose backward then computes no critic gradient. It reads the live
    /// weights (their storage, detached), not a snapshot.
    pub fn q_fixed(&self, s: &Tensor, a: &Tensor) -> Result<Tensor> {
        let x = self.net.spread(&Tensor::cat(&[s, a], D::Minus1)?)?;
        self.net.forward_fixed(&x)?.squeeze(D::Minus1)
    }
    /// The ensemble mean of [`Critics::q_fixed`], [B].
    pub fn mean_q_fixed(&self, s: &Tensor, a: &Tensor) -> Result<Tensor> {
        self.q_fixed(s, a)?.mean(0)
    }
    /// [`Critics::mean_q`] without a gradient (the E-step's values, TD targets).
    pub fn mean_q_infer(&self, s: &Tensor, a: &Tensor) -> Result<Tensor> {
        self.q_infer(s, a)?.mean(0)
    }
    /// [`Critics::q`] without a gradient: every member's value, [N_q, B].
    pub fn q_infer(&self, s: &Tensor, a: &Tensor) -> Result<Tensor> {
        let x = self.net.spread(&Tensor::cat(&[s, a], D::Minus1)?)?;
        self.net.infer(&x)?.squeeze(D::Minus1)
    }
    /// [`Critics::q_infer`] at `states` [M, S], each with `per` candidates of `a` [M * per, A]
    /// (state-major, the E-step's layout): the same values bit for bit, the first layer's
    /// states' part computed once per state instead of once per candidate
    /// ([`super::shared_state`]). [N_q, M * per].
    pub fn q_infer_at_states(&self, states: &Tensor, a: &Tensor, per: usize) -> Result<Tensor> {
        let l0 = &self.net.layers[0];
        let (members, width, hidden) = l0.w.dims3()?;
        let ((m, s_dim), (rows, a_dim)) = (states.dims2()?, a.dims2()?);
        if width != s_dim + a_dim || rows != m * per {
            candle_core::bail!("critics at states: {m} states x {per} candidates, {s_dim} + {a_dim} inputs, against {rows} candidate rows and {width} inputs");
        }
        let d = shared_state::Dims { members, states: m, per, s_dim, a_dim, hidden };
        // The shared-state layer where it gives the plain layer's values (on the CPU, at the
        // shapes `shared_state::applies` takes), the plain layer on repeated rows otherwise.
        let on_cpu = states.device().is_cpu() && l0.w.device().is_cpu();
        let first = if on_cpu && shared_state::applies(d) {
            let (s, a, w, b) = (vec_of(states)?, vec_of(a)?, vec_of(l0.w.as_tensor())?, vec_of(l0.b.as_tensor())?);
            shared_state::layer(&s, &a, &w, &b, d, self.net.layers.len() > 1)
        } else {
            None
        };
        match first {
            Some(h) => {
                let h = Tensor::from_vec(h, (members, m * per, hidden), states.device())?;
                self.net.infer_from(1, h)?.squeeze(D::Minus1)
            }
            None => self.q_infer(&repeat_rows(states, per)?, a),
        }
    }
}

/// Samples tanh(mu + sigma eps): mu, log_std [B, A] -> [B, A], detached: a sampled action
/// is data, not a function of the policy's parameters (eq 11 differentiates log pi(a_i | s)
/// in theta at fixed a_i; through a_i the loss would push |a| towards 1 and always shrink
/// the std).
pub fn sample_tanh_gaussian(mu: &Tensor, log_std: &Tensor, rng: &mut Rng) -> Result<Tensor> {
    let eps = normal_tensor(mu.dims(), rng, mu.device())?;
    Ok((mu + (log_std.exp()? * eps)?)?.tanh()?.detach())
}

/// Standard normal draws of `shape` from `rng`.
pub fn normal_tensor(shape: &[usize], rng: &mut Rng, dev: &Device) -> Result<Tensor> {
    let n = shape.iter().product();
    Tensor::from_vec(rng.normals(n), shape, dev)
}

/// Each row of `t` [M, D] repeated `per` times in a row: [M * per, D] (state-major, as the
/// batched E-step and M-step lay out a state's candidates).
pub fn repeat_rows(t: &Tensor, per: usize) -> Result<Tensor> {
    let (m, d) = t.dims2()?;
    t.unsqueeze(1)?.broadcast_as((m, per, d))?.reshape((m * per, d))
}

/// A tensor's values, flattened, as f32.
pub fn vec_of(t: &Tensor) -> Result<Vec<f32>> {
    t.flatten_all()?.to_dtype(DType::F32)?.to_vec1::<f32>()
}

/// A scalar tensor's value.
pub fn scalar(t: &Tensor) -> Result<f32> {
    t.to_dtype(DType::F32)?.to_scalar::<f32>()
}

#[cfg(test)]
mod tests {
    use super::super::params::InitialWeights;
    use super::super::test_tensors::bits;
    use super::*;

    #[test]
    fn ensemble_members_are_independent_maps() {
        let dev = Device::Cpu;
        let mut p = Params::default();
        let mut rng = Rng::new(1);
        let init =
            InitialWeights::draw(&[NetSpec { name: "l", members: 2, sizes: vec![3, 1] }], &mut rng, &dev).unwrap();
        let l = EnsembleLinear::new(&init.vb().pp("l").pp("l0"), &mut p).unwrap();
        let x = Tensor::from_vec(vec![1f32, 0., 0., 0., 1., 0.], (2, 1, 3), &dev).unwrap();
        let y = l.forward(&x, false).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let w = l.w.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let b = l.b.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        // Member 0 sees e1: w[0,0,0] + b0; member 1 sees e2: w[1,1,0] + b1.
        assert!((y[0] - (w[0] + b[0])).abs() < 1e-6 && (y[1] - (w[4] + b[1])).abs() < 1e-6);
    }

    #[test]
    fn tanh_gaussian_log_prob_by_hand() {
        let dev = Device::Cpu;
        // mu 0, sigma 1, a = tanh(0.5) = 0.462117: log N(0.5) = -0.125 - 0.918939 = -1.043939,
        // log(1 - a^2) = log(0.786448) = -0.240229 -> log pi = -0.803710 per dim.
        let mu = Tensor::zeros((1, 1), DType::F32, &dev).unwrap();
        let ls = Tensor::zeros((1, 1), DType::F32, &dev).unwrap();
        let a = Tensor::new(&[[0.462_117f32]], &dev).unwrap();
        let lp = tanh_gaussian_log_prob(&mu, &ls, &a).unwrap().to_vec1::<f32>().unwrap();
        assert!((lp[0] + 0.803_71).abs() < 1e-3, "{lp:?}");
    }

    #[test]
    fn the_log_std_bound_is_soft() {
        // sigmoid(0) = 0.5: -1.5 + 2.5 * 0.5 = -0.25. Far below the floor (raw -20) the value
        // sits at the floor but the gradient is still positive (a clamp would give 0 there).
        let dev = Device::Cpu;
        let x = Var::from_tensor(&Tensor::new(&[0f32, -20.0], &dev).unwrap()).unwrap();
        let y = soft_bound(x.as_tensor(), -1.5, 1.0).unwrap();
        let v = y.to_vec1::<f32>().unwrap();
        assert!((v[0] + 0.25).abs() < 1e-6 && (v[1] + 1.5).abs() < 1e-6, "{v:?}");
        let g = y.sum_all().unwrap().backward().unwrap();
        let d = g.get(x.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        // d/dx = 2.5 sigmoid'(x): 0.625 at 0, 2.5 e^-20 > 0 at -20.
        assert!((d[0] - 0.625).abs() < 1e-6 && d[1] > 0.0, "{d:?}");
    }

    #[test]
    fn gaussian_kl_by_hand() {
        let dev = Device::Cpu;
        // p = N(1, 1), q = N(0, e^2): log e - 0 + (1 + 1) / (2 e^2) - 0.5 = 1 + 0.135335 - 0.5.
        let t = |v: f32| Tensor::new(&[[v]], &dev).unwrap();
        let kl = gaussian_kl(&t(1.0), &t(0.0), &t(0.0), &t(1.0)).unwrap().to_vec1::<f32>().unwrap();
        assert!((kl[0] - 0.635_335).abs() < 1e-5, "{kl:?}");
    }

    #[test]
    fn batched_matmuls_agree_with_a_plain_sum_whichever_library_runs_them() {
        // The layer's (K, rows, in) x (K, in, out) product, and the transposed operands the
        // backward pass multiplies, against sums in f64: what the gemm crate and the `mkl`
        // feature's sgemm must both give (docs/performance.md).
        let dev = Device::Cpu;
        let mut rng = Rng::new(7);
        let (k, r, i, o) = (3, 5, 7, 4);
        let mut draw = |n: usize| (0..n).map(|_| rng.symmetric()).collect::<Vec<f32>>();
        let (x, w) = (draw(k * r * i), draw(k * i * o));
        let xt = Tensor::from_vec(x.clone(), (k, r, i), &dev).unwrap();
        let wt = Tensor::from_vec(w.clone(), (k, i, o), &dev).unwrap();
        let want = |m: usize, a: usize, c: usize| {
            (0..i).map(|j| x[(m * r + a) * i + j] as f64 * w[(m * i + j) * o + c] as f64).sum::<f64>()
        };
        let check = |got: &Tensor, rows: usize, cols: usize, at: &dyn Fn(usize, usize, usize) -> f64| {
            let v = got.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            for m in 0..k {
                for a in 0..rows {
                    for c in 0..cols {
                        let (g, e) = (v[(m * rows + a) * cols + c] as f64, at(m, a, c));
                        assert!((g - e).abs() < 1e-5 * (1.0 + e.abs()), "member {m} [{a},{c}]: {g} vs {e}");
                    }
                }
            }
        };
        check(&xt.matmul(&wt).unwrap(), r, o, &want);
        // (x W)^T = W^T x^T from transposed, non-contiguous views of both.
        let t = wt.transpose(1, 2).unwrap().matmul(&xt.transpose(1, 2).unwrap()).unwrap();
        check(&t, o, r, &|m, c, a| want(m, a, c));
    }

    #[test]
    fn infer_gives_forwards_values_bit_for_bit() {
        // A 3-member MLP 4 -> 5 -> 5 -> 2 on 6 rows per member: the values-only forward (bias and
        // ReLU in place, no graph) against the graph-recording one, and its output has no
        // gradient to give (no graph: backward finds no variable).
        let dev = Device::Cpu;
        let mut p = Params::default();
        let mut rng = Rng::new(5);
        let spec = NetSpec { name: "m", members: 3, sizes: vec![4, 5, 5, 2] };
        let init = InitialWeights::draw(&[spec], &mut rng, &dev).unwrap();
        let net = EnsembleMlp::new(&init.vb().pp("m"), &mut p).unwrap();
        let x = normal_tensor(&[3, 6, 4], &mut rng, &dev).unwrap();
        let (a, b) = (net.forward(&x).unwrap(), net.infer(&x).unwrap());
        assert_eq!(a.dims(), b.dims());
        assert_eq!(bits(&a), bits(&b));
        // Both are candle's own ops' values (matmul, broadcast_add, relu), not only each other's.
        let mut plain = x.clone();
        for (i, l) in net.layers.iter().enumerate() {
            plain = plain.matmul(l.w.as_tensor()).unwrap().broadcast_add(l.b.as_tensor()).unwrap();
            if i + 1 < net.layers.len() {
                plain = plain.relu().unwrap();
            }
        }
        assert_eq!(bits(&a), bits(&plain));
        // Some hidden units are cut by the ReLU (negative pre-activations exist), so the test
        // exercises both branches.
        let h = net.layers[0].forward(&x, false).unwrap();
        assert!(h.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().any(|v| *v < 0.0));
        assert!(b.sum_all().unwrap().backward().unwrap().get(net.layers[0].w.as_tensor()).is_none());
    }

    #[test]
    fn critics_held_fixed_give_the_same_values_and_action_gradient_and_no_weight_gradient() {
        // Two critics over (s, a) with s 3-wide and a 2-wide, 6 rows; a = tanh(v) for a variable
        // v, as an actor's output: Q's values and v's gradient of mean Q are the plain forward's
        // bit for bit, and the store holds nothing for any critic weight.
        let dev = Device::Cpu;
        let mut p = Params::default();
        let mut rng = Rng::new(8);
        let init = InitialWeights::draw(&[Critics::spec("q", 2, 3, 2, 5)], &mut rng, &dev).unwrap();
        let critics = Critics::new(&init.vb().pp("q"), &mut p).unwrap();
        let s = normal_tensor(&[6, 3], &mut rng, &dev).unwrap();
        let v = Var::from_tensor(&normal_tensor(&[6, 2], &mut rng, &dev).unwrap()).unwrap();
        let a = v.as_tensor().tanh().unwrap();
        let (plain, fixed) = (critics.q(&s, &a).unwrap(), critics.q_fixed(&s, &a).unwrap());
        assert_eq!(bits(&plain), bits(&fixed));
        let gp = critics.mean_q(&s, &a).unwrap().mean_all().unwrap().backward().unwrap();
        let gf = critics.mean_q_fixed(&s, &a).unwrap().mean_all().unwrap().backward().unwrap();
        assert_eq!(bits(gp.get(v.as_tensor()).unwrap()), bits(gf.get(v.as_tensor()).unwrap()));
        for l in &critics.net.layers {
            assert!(gp.get(l.w.as_tensor()).is_some() && gp.get(l.b.as_tensor()).is_some());
            assert!(gf.get(l.w.as_tensor()).is_none() && gf.get(l.b.as_tensor()).is_none());
        }
    }

    #[test]
    fn polyak_in_place_is_candles_formula_bit_for_bit() {
        // The in-place mix against (t * (1 - tau)) + (s * tau) computed with candle's ops.
        let dev = Device::Cpu;
        let mut p = Params::default();
        let mut rng = Rng::new(6);
        let spec = |name| NetSpec { name, members: 2, sizes: vec![3, 4, 1] };
        let init = InitialWeights::draw(&[spec("a"), spec("b")], &mut rng, &dev).unwrap();
        let a = EnsembleMlp::new(&init.vb().pp("a"), &mut p).unwrap();
        let b = EnsembleMlp::new(&init.vb().pp("b"), &mut p).unwrap();
        let tau = 0.005;
        let expected: Vec<Vec<u32>> = b
            .layers
            .iter()
            .zip(&a.layers)
            .flat_map(|(t, s)| [(&t.w, &s.w), (&t.b, &s.b)])
            .map(|(t, s)| bits(&((t.as_tensor() * (1.0 - tau)).unwrap() + (s.as_tensor() * tau).unwrap()).unwrap()))
            .collect();
        b.polyak(&a, tau).unwrap();
        let got: Vec<Vec<u32>> = b.layers.iter().flat_map(|l| [bits(l.w.as_tensor()), bits(l.b.as_tensor())]).collect();
        assert_eq!(got, expected);
    }

    #[test]
    fn polyak_moves_targets_towards_sources() {
        let dev = Device::Cpu;
        let mut p = Params::default();
        let mut rng = Rng::new(2);
        let spec = |name| NetSpec { name, members: 1, sizes: vec![2, 3, 1] };
        let init = InitialWeights::draw(&[spec("a"), spec("b")], &mut rng, &dev).unwrap();
        let a = EnsembleMlp::new(&init.vb().pp("a"), &mut p).unwrap();
        let b = EnsembleMlp::new(&init.vb().pp("b"), &mut p).unwrap();
        let before = b.layers[0].w.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let src = a.layers[0].w.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        b.polyak(&a, 0.25).unwrap();
        let after = b.layers[0].w.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        for i in 0..after.len() {
            assert!((after[i] - (0.75 * before[i] + 0.25 * src[i])).abs() < 1e-6);
        }
    }
}
