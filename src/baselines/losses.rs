//! The baselines' losses and targets as pure functions (numbers in, numbers or a loss tensor
//! out), each pinned by a hand-worked test.
//!
//! SAC-Lagrangian: the soft TD target, the cost TD target (`losses::td_targets`), the actor's
//! Lagrangian loss, the temperature's loss and the multiplier's loss against the budget.
//! FNI-RL: state-level fear from a model rollout, the SMBPO violation penalty, the critic target
//! with the fear term, the fear multiplier's loss, and the ensemble model's Gaussian NLL.

use candle_core::{Result, Tensor, D};

/// SAC's soft target: y = r + gamma (1 - done) (min_i Q'_i(s', a') - alpha log pi(a'|s')).
pub fn soft_td_targets(
    r: &[f32],
    done: &[f32],
    q_next_min: &[f32],
    log_pi_next: &[f32],
    alpha: f64,
    gamma: f64,
) -> Vec<f32> {
    (0..r.len())
        .map(|i| r[i] + (gamma as f32) * (1.0 - done[i]) * (q_next_min[i] - alpha as f32 * log_pi_next[i]))
        .collect()
}

/// SAC-Lag's actor loss, mean over rows of (alpha log pi - min Q_R + lambda Q_C) / (1 + lambda):
/// the Lagrangian of "maximise the soft return subject to E[Q_C] <= budget", normalised by
/// 1 + lambda as OmniSafe's SACLag does so a growing lambda does not blow up the step size.
pub fn sac_lag_actor_loss(log_pi: &Tensor, q_min: &Tensor, q_cost: &Tensor, alpha: f64, lambda: f64) -> Result<Tensor> {
    let l = (((log_pi * alpha)? - q_min)? + (q_cost * lambda)?)?;
    l.mean_all()? / (1.0 + lambda)
}

/// The temperature's loss (SAC v2, eq 18, in log alpha): -mean(log alpha (log pi + H_target)),
/// log pi taken as data. Its gradient in log alpha is -(mean log pi + H_target): alpha grows
/// while the policy's entropy (-log pi) is below the target.
pub fn alpha_loss(log_alpha: &Tensor, log_pi: &Tensor, target_entropy: f64) -> Result<Tensor> {
    let gap = log_pi.detach().affine(1.0, target_entropy)?.mean_all()?;
    log_alpha.broadcast_mul(&gap)?.neg()?.sum_all()
}

/// The multiplier's loss: -lambda (J_C - d), J_C the batch's mean Q_C(s, pi(s)) taken as data:
/// gradient descent raises lambda while the expected cost exceeds the budget `d`.
pub fn lambda_loss(lambda: &Tensor, expected_cost: f64, budget: f64) -> Result<Tensor> {
    (lambda * -(expected_cost - budget))?.sum_all()
}

/// The budget on the discounted cost critic for a per-step cost budget: d = c / (1 - gamma)
/// (a constant per-step cost c forever has that discounted sum).
pub fn discounted_budget(per_step: f64, gamma: f64) -> f64 {
    per_step / (1.0 - gamma)
}

/// FNI-RL's state-level fear from a model rollout of H steps, per start state [B]:
/// fear = w P(violation within H) + (1 - w) clamp(mean sigma at the last step, 0, 1), where
/// P(violation within H) = 1 - prod_t (1 - p_t), the soft form of the public code's "share of
/// rollouts that violated" (violating rollouts stop there). `p` [H, B] per-step violation
/// probabilities, `sigma_last` [B]. w = 0.9 in the public code.
pub fn rollout_fear(p: &Tensor, sigma_last: &Tensor, w: f64) -> Result<Tensor> {
    let survive = p.affine(-1.0, 1.0)?.clamp(0.0, 1.0)?;
    let mut all = survive.get(0)?;
    for t in 1..p.dim(0)? {
        all = (all * survive.get(t)?)?;
    }
    all.affine(-w, w)? + (sigma_last.clamp(0.0, 1.0)? * (1.0 - w))?
}

/// SMBPO's violation cost C = (r_max - r_min) / gamma^H - r_max + (1 - gamma) beta / gamma^H
/// (FNI-RL adds the fear term beta): a violation's absorbing value -C / (1 - gamma) is below
/// that of every trajectory that stays safe for H steps.
pub fn smbpo_penalty(r_min: f64, r_max: f64, gamma: f64, horizon: usize, beta: f64) -> f64 {
    let g = gamma.powi(horizon as i32);
    (r_max - r_min) / g - r_max + (1.0 - gamma) * beta / g
}

/// FNI-RL's critic target per row: on a violation -C / (1 - gamma); otherwise
/// r + gamma (1 - done) (min Q'(s', a') - beta fear(s')).
#[allow(clippy::too_many_arguments)]
pub fn fni_td_targets(
    r: &[f32],
    done: &[f32],
    violation: &[f32],
    q_next_min: &[f32],
    fear_next: &[f32],
    beta: f64,
    gamma: f64,
    penalty: f64,
) -> Vec<f32> {
    (0..r.len())
        .map(|i| {
            if violation[i] > 0.5 {
                (-penalty / (1.0 - gamma)) as f32
            } else {
                r[i] + gamma as f32 * (1.0 - done[i]) * (q_next_min[i] - beta as f32 * fear_next[i])
            }
        })
        .collect()
}

/// FNI-RL's protagonist loss: mean(beta fear(s) - Q(s, a ~ pi)) (no entropy term, as the code).
pub fn fni_actor_loss(fear: &Tensor, q: &Tensor, beta: f64) -> Result<Tensor> {
    ((fear * beta)? - q)?.mean_all()
}

/// The fear multiplier's loss: mean(log beta (target - fear)), fear taken as data: beta grows
/// while the fear is above its target (0.5 in the public code).
pub fn beta_loss(log_beta: &Tensor, fear: &Tensor, target: f64) -> Result<Tensor> {
    let gap = fear.detach().affine(-1.0, target)?.mean_all()?;
    log_beta.broadcast_mul(&gap)?.sum_all()
}

/// The ensemble's Gaussian NLL (FNI-RL / PETS): mean over members and rows of
/// sum_d ((t - mu)^2 exp(-log var) + log var), plus 0.01 (sum max_log_var - sum min_log_var)
/// so the learnable bounds stay tight.
pub fn ensemble_gaussian_nll(
    target: &Tensor,
    mu: &Tensor,
    log_var: &Tensor,
    max_log_var: &Tensor,
    min_log_var: &Tensor,
) -> Result<Tensor> {
    let inv = log_var.neg()?.exp()?;
    let per_row = (((target - mu)?.sqr()? * inv)? + log_var)?.sum(D::Minus1)?;
    let bounds = ((max_log_var.sum_all()? - min_log_var.sum_all()?)? * 0.01)?;
    per_row.mean_all()? + bounds
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn t(v: &[f32]) -> Tensor {
        Tensor::from_slice(v, v.len(), &Device::Cpu).unwrap()
    }
    fn val(x: &Tensor) -> f32 {
        x.to_scalar::<f32>().unwrap()
    }

    #[test]
    fn soft_targets_by_hand() {
        // r 1, gamma 0.9, Q' 10, alpha 0.2, log pi' -2: 1 + 0.9 (10 + 0.4) = 10.36; done: 1.
        let y = soft_td_targets(&[1.0, 1.0], &[0.0, 1.0], &[10.0, 10.0], &[-2.0, -2.0], 0.2, 0.9);
        assert!((y[0] - 10.36).abs() < 1e-5 && y[1] == 1.0, "{y:?}");
    }

    #[test]
    fn the_sac_lag_actor_loss_by_hand() {
        // Rows (log pi, Q_R, Q_C) = (-1, 5, 2) and (-3, 1, 0); alpha 0.5, lambda 1:
        // (-0.5 - 5 + 2) = -3.5 and (-1.5 - 1 + 0) = -2.5, mean -3, / 2 = -1.5.
        let l = sac_lag_actor_loss(&t(&[-1.0, -3.0]), &t(&[5.0, 1.0]), &t(&[2.0, 0.0]), 0.5, 1.0).unwrap();
        assert!((val(&l) + 1.5).abs() < 1e-6);
    }

    #[test]
    fn alpha_and_lambda_move_the_right_way() {
        // log pi mean -1 (entropy 1), target entropy -2 (SAC's -|A|): gap = -1 - 2 = -3;
        // loss = -log alpha * -3 = 3 log alpha, 0 at log alpha 0 with gradient +3: descent
        // lowers alpha (the entropy 1 is above the target, less bonus is needed).
        let la = Var::new(&[0f32], &Device::Cpu).unwrap();
        let loss = alpha_loss(la.as_tensor(), &t(&[-0.5, -1.5]), -2.0).unwrap();
        let g = loss.backward().unwrap().get(la.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        assert!(val(&loss).abs() < 1e-6 && (g[0] - 3.0).abs() < 1e-6, "{g:?}");
        // lambda 0.5, J_C 3 over a budget of 2.5: loss -0.5 * 0.5 = -0.25, gradient -0.5
        // (descent raises lambda).
        let lam = Var::new(&[0.5f32], &Device::Cpu).unwrap();
        let loss = lambda_loss(lam.as_tensor(), 3.0, 2.5).unwrap();
        let g = loss.backward().unwrap().get(lam.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        assert!((val(&loss) + 0.25).abs() < 1e-6 && (g[0] + 0.5).abs() < 1e-6);
        // Safety-Gymnasium's 25 per 1000 steps, gamma 0.99: 0.025 / 0.01 = 2.5.
        assert!((discounted_budget(0.025, 0.99) - 2.5).abs() < 1e-12);
    }

    #[test]
    fn rollout_fear_by_hand() {
        // Two states over H = 2. State 1: p = 0.5 then 0.2: survive 0.5 * 0.8 = 0.4, violate 0.6;
        // sigma 0.3: 0.9 * 0.6 + 0.1 * 0.3 = 0.57. State 2: p = 0, 0: 0; sigma 2 -> 1: 0.1.
        let p = Tensor::from_slice(&[0.5f32, 0.0, 0.2, 0.0], (2, 2), &Device::Cpu).unwrap();
        let f = rollout_fear(&p, &t(&[0.3, 2.0]), 0.9).unwrap().to_vec1::<f32>().unwrap();
        assert!((f[0] - 0.57).abs() < 1e-6 && (f[1] - 0.1).abs() < 1e-6, "{f:?}");
    }

    #[test]
    fn the_smbpo_penalty_by_hand() {
        // r in [-31, 20.5], gamma 0.99, H 5 (gamma^5 = 0.950990), beta 1:
        // 51.5 / 0.950990 = 54.154071; - 20.5; + 0.01 / 0.950990 = 0.010515 -> 33.664586.
        let c = smbpo_penalty(-31.0, 20.5, 0.99, 5, 1.0);
        assert!((c - 33.664_586).abs() < 1e-4, "{c}");
        // A violation row's target is the absorbing value -C / (1 - gamma) = -3366.4586.
        let y = fni_td_targets(
            &[0.3, 0.3, 0.3],
            &[0.0, 1.0, 1.0],
            &[0.0, 0.0, 1.0],
            &[10.0, 10.0, 10.0],
            &[0.5, 0.5, 0.5],
            2.0,
            0.99,
            c,
        );
        // Row 1: 0.3 + 0.99 (10 - 2 * 0.5) = 9.21; row 2 (terminal): 0.3; row 3: -3366.4586.
        assert!((y[0] - 9.21).abs() < 1e-5 && (y[1] - 0.3).abs() < 1e-6 && (y[2] + 3366.4586).abs() < 0.01, "{y:?}");
    }

    #[test]
    fn the_fni_actor_and_beta_losses_by_hand() {
        // fear (0.2, 0.6), Q (1, 3), beta 2: (0.4 - 1) and (1.2 - 3): mean (-0.6 - 1.8) / 2 = -1.2.
        let l = fni_actor_loss(&t(&[0.2, 0.6]), &t(&[1.0, 3.0]), 2.0).unwrap();
        assert!((val(&l) + 1.2).abs() < 1e-6);
        // Mean fear 0.4 under the target 0.5: loss log beta * 0.1, gradient +0.1 (beta falls).
        let lb = Var::new(&[0f32], &Device::Cpu).unwrap();
        let loss = beta_loss(lb.as_tensor(), &t(&[0.2, 0.6]), 0.5).unwrap();
        let g = loss.backward().unwrap().get(lb.as_tensor()).unwrap().to_vec1::<f32>().unwrap();
        assert!((g[0] - 0.1).abs() < 1e-6, "{g:?}");
    }

    #[test]
    fn the_ensemble_nll_by_hand() {
        // One member, one row, two dims: t - mu = (1, 2), log var = (0, ln 4):
        // 1 * 1 + 0 + 4 / 4 + 1.386294 = 3.386294; bounds sum(0.5, 0.5) - sum(-10, -10) = 21,
        // * 0.01 = 0.21 -> 3.596294.
        let dev = Device::Cpu;
        let m = |v: [f32; 2]| Tensor::from_slice(&v, (1, 1, 2), &dev).unwrap();
        let l = ensemble_gaussian_nll(
            &m([1.0, 2.0]),
            &m([0.0, 0.0]),
            &m([0.0, 4f32.ln()]),
            &m([0.5, 0.5]),
            &m([-10.0, -10.0]),
        )
        .unwrap();
        assert!((val(&l) - 3.596_294).abs() < 1e-5, "{}", val(&l));
    }
}
