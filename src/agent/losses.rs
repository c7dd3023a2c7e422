//! The offline losses of eq (16)-(19) as tensor functions, and the pure target computations
//! they use (eq 17's signal targets, TD targets), each pinned by a hand-worked test.

use candle_core::{Result, Tensor, D};

use crate::agent::buffer::Row;
use crate::agent::fear::Signals;

/// Eq (16)'s Gaussian term: mean over members, rows and dims of
/// -log N(target; mu, sigma^2) = 0.5 ((target - mu) / sigma)^2 + log sigma + 0.5 log 2 pi.
pub fn gaussian_nll(target: &Tensor, mu: &Tensor, log_std: &Tensor) -> Result<Tensor> {
    let z = (target - mu)?.div(&log_std.exp()?)?;
    ((z.sqr()? * 0.5)? + log_std)?.affine(1.0, 0.5 * (2.0 * std::f64::consts::PI).ln())?.mean_all()
}

/// Eq (16)'s collision term: binary cross-entropy on logits, mean over all entries:
/// max(x, 0) - x y + log(1 + exp(-|x|)).
pub fn bce_with_logits(logits: &Tensor, targets: &Tensor) -> Result<Tensor> {
    let pos = logits.relu()?;
    let soft = ((logits.abs()?.neg()?.exp()? + 1.0)?).log()?;
    ((pos - logits.broadcast_mul(targets)?)? + soft)?.mean_all()
}

/// Mean squared error of an ensemble's predictions [N, B] against targets [B].
pub fn ensemble_mse(pred: &Tensor, target: &Tensor) -> Result<Tensor> {
    pred.broadcast_sub(&target.unsqueeze(0)?)?.sqr()?.mean_all()
}

/// r + gamma (1 - done) q_next, per row.
pub fn td_targets(r: &[f32], done: &[f32], q_next: &[f32], gamma: f64) -> Vec<f32> {
    r.iter().zip(done).zip(q_next).map(|((r, d), q)| r + gamma as f32 * (1.0 - d) * q).collect()
}

/// Eq (17)'s four targets for one stored row:
/// (1 - y, clip(0.5 +- tanh(r), 0, 1) with + for long rows, min(1, 1.5 Fear), max(0, 1 - 1.5 Fear)).
pub fn gate_targets(row: &Row) -> [f32; 4] {
    let t = row.r.tanh();
    let reward = if row.long { 0.5 + t } else { 0.5 - t };
    [1.0 - row.y as u8 as f32, reward.clamp(0.0, 1.0), (1.5 * row.fear).min(1.0), (1.0 - 1.5 * row.fear).max(0.0)]
}

/// Eq (4)'s trainable parameters as tensors for eq (17): the raw decays and gains (eta =
/// sigmoid(raw), gamma = sigmoid(raw)), and the gate's W_5HT, W_NE and bias as they are.
pub struct GateTensors<'a> {
    pub raw_eta_ne: &'a Tensor,
    pub raw_gamma_ne: &'a Tensor,
    pub raw_eta_5ht: &'a Tensor,
    pub raw_gamma_5ht: &'a Tensor,
    pub w_5ht: &'a Tensor,
    pub w_ne: &'a Tensor,
    pub bias: &'a Tensor,
}

/// Eq (17) along one window of a stored episode: the signals recomputed by eq (4) with the
/// trainable parameters, starting from `start` (0.5 / 0.5 when the window opens the episode;
/// otherwise the signals replayed over the episode's earlier rows, without gradient), against
/// the four targets, weighted by `w` = (safe, reward, NE, 5-HT), mean over the window's steps.
pub fn gate_loss(p: &GateTensors, start: Signals, window: &[&Row], w: [f64; 4]) -> Result<Tensor> {
    let sig = |t: &Tensor| candle_nn::ops::sigmoid(t);
    let (eta_ne, gamma_ne, eta_5ht, gamma_5ht) =
        (sig(p.raw_eta_ne)?, sig(p.raw_gamma_ne)?, sig(p.raw_eta_5ht)?, sig(p.raw_gamma_5ht)?);
    let dev = p.raw_eta_ne.device();
    let mut ne = Tensor::new(start.ne as f32, dev)?;
    let mut sh = Tensor::new(start.serotonin as f32, dev)?;
    let mut total = Tensor::new(0f32, dev)?;
    for row in window {
        let f = row.fear as f64;
        ne = ((&eta_ne * &ne)? + (&gamma_ne * f)?)?;
        sh = ((&eta_5ht * &sh)? + (&gamma_5ht * (1.0 - f))?)?;
        let g = sig(&((p.w_5ht * &sh)? - (p.w_ne * &ne)? + p.bias)?)?;
        let [t_safe, t_reward, t_ne, t_5ht] = gate_targets(row);
        let term = ((((g.affine(1.0, -t_safe as f64)?.sqr()? * w[0])?
            + (g.affine(1.0, -t_reward as f64)?.sqr()? * w[1])?)?
            + (ne.affine(1.0, -t_ne as f64)?.sqr()? * w[2])?)?
            + (sh.affine(1.0, -t_5ht as f64)?.sqr()? * w[3])?)?;
        total = (total + term)?;
    }
    total / window.len().max(1) as f64
}

/// Mean over the last dimension's squared differences, then over rows.
pub fn mean_sq_dist(a: &Tensor, b: &Tensor) -> Result<Tensor> {
    (a - b)?.sqr()?.sum(D::Minus1)?.mean_all()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::buffer::NO_BOUND;
    use crate::env::observation::OBS_DIM;
    use candle_core::Device;

    fn t(v: &[f32]) -> Tensor {
        Tensor::from_slice(v, (1, v.len()), &Device::Cpu).unwrap()
    }

    #[test]
    fn gaussian_nll_by_hand() {
        // target 1, mu 0, log sigma 0: 0.5 + 0 + 0.918939 = 1.418939;
        // target 2, mu 0, log sigma ln 2: 0.5 + 0.693147 + 0.918939 = 2.112086. Mean 1.765512.
        let v = gaussian_nll(&t(&[1.0, 2.0]), &t(&[0.0, 0.0]), &t(&[0.0, 2f32.ln()])).unwrap();
        assert!((v.to_scalar::<f32>().unwrap() - 1.765_512).abs() < 1e-5);
    }

    #[test]
    fn bce_by_hand() {
        // logit 0: ln 2 = 0.693147 whatever the target; logit 2, target 1: ln(1 + e^-2) = 0.126928.
        let v = bce_with_logits(&t(&[0.0, 2.0]), &t(&[0.0, 1.0])).unwrap().to_scalar::<f32>().unwrap();
        assert!((v - (std::f32::consts::LN_2 + 0.126_928) / 2.0).abs() < 1e-5, "{v}");
    }

    #[test]
    fn td_targets_stop_at_terminals() {
        assert_eq!(td_targets(&[1.0, 1.0], &[0.0, 1.0], &[10.0, 10.0], 0.5), vec![6.0, 1.0]);
    }

    fn row(long: bool, y: bool, r: f32, fear: f32) -> Row {
        Row {
            s: [0.0; OBS_DIM],
            a: [0.0; 2],
            s_next: [0.0; OBS_DIM],
            r,
            c: 0.0,
            fear,
            long,
            y,
            col: false,
            done: false,
            episode: 0,
            step: 0,
            bound_next: NO_BOUND,
        }
    }

    #[test]
    fn eq17_targets_by_hand() {
        // Long row, r = 0.5: tanh 0.462117 -> 0.962117; Fear 0.4: min(1, 0.6), max(0, 0.4).
        let g = gate_targets(&row(true, false, 0.5, 0.4));
        assert!((g[0] - 1.0).abs() < 1e-6 && (g[1] - 0.962_117).abs() < 1e-5);
        assert!((g[2] - 0.6).abs() < 1e-6 && (g[3] - 0.4).abs() < 1e-6);
        // Short row of a crashed episode, r = 2: 0.5 - 0.964028 -> clipped to 0; Fear 0.9: 1, 0.
        assert_eq!(gate_targets(&row(false, true, 2.0, 0.9)), [0.0, 0.0, 1.0, 0.0]);
    }

    #[test]
    fn gate_loss_by_hand_for_one_step() {
        // raw 0 -> eta = gamma = 0.5. From 0.5: NE = 0.25 + 0.5 F, 5HT = 0.25 + 0.5 (1 - F).
        // F = 0.4: NE = 0.45, 5HT = 0.55, g = sigmoid(0.1) = 0.524979.
        // Long, y = 0, r = 0: targets 1, 0.5, 0.6, 0.4.
        // loss = (0.524979 - 1)^2 + (0.024979)^2 + (0.45 - 0.6)^2 + (0.55 - 0.4)^2
        //      = 0.225645 + 0.000624 + 0.0225 + 0.0225 = 0.271269.
        let z = Tensor::new(0f32, &Device::Cpu).unwrap();
        let one = Tensor::new(1f32, &Device::Cpu).unwrap();
        let p = GateTensors {
            raw_eta_ne: &z,
            raw_gamma_ne: &z,
            raw_eta_5ht: &z,
            raw_gamma_5ht: &z,
            w_5ht: &one,
            w_ne: &one,
            bias: &z,
        };
        let r = row(true, false, 0.0, 0.4);
        let l = gate_loss(&p, Signals::default(), &[&r], [1.0; 4]).unwrap().to_scalar::<f32>().unwrap();
        assert!((l - 0.271_269).abs() < 1e-5, "{l}");
        // A window opening mid-episode at NE 0.8, 5HT 0.2 (a frightened start), same row:
        // NE = 0.4 + 0.2 = 0.6, 5HT = 0.1 + 0.3 = 0.4, g = sigmoid(-0.2) = 0.450166.
        // loss = (0.450166 - 1)^2 + (0.450166 - 0.5)^2 + (0.6 - 0.6)^2 + (0.4 - 0.4)^2
        //      = 0.302317 + 0.002483 = 0.304800.
        let start = Signals { ne: 0.8, serotonin: 0.2 };
        let l = gate_loss(&p, start, &[&r], [1.0; 4]).unwrap().to_scalar::<f32>().unwrap();
        assert!((l - 0.304_800).abs() < 1e-5, "{l}");
    }
}
