//! Eq (6)-(10): the long-term policy's E-step. For N_c candidates drawn from the old policy,
//! the fear cost Psi (eq 6), the posterior weights softmax((Q_R - lambda Psi) / eta) (eq 9-10,
//! the sample-based MPO E-step), the temperature eta fitted by the KL dual, and lambda for
//! E_q[Psi] <= eps_F: by projected dual ascent (one lambda for all states) or solved at each
//! state. Pure functions on f64 slices.

/// Eq (6): Psi = phi * Q_cost * (1 - gamma) + (1 - phi) * Fear. Q_cost estimates a discounted
/// sum of per-step costs in [0, 1], so (1 - gamma) brings it to Fear's [0, 1] scale. Without
/// Fear (combo 4) Psi = Q_cost * (1 - gamma).
pub fn fear_cost(q_cost: f64, fear: f64, phi: f64, gamma: f64, with_fear: bool) -> f64 {
    let cost = q_cost * (1.0 - gamma);
    if with_fear {
        phi * cost + (1.0 - phi) * fear
    } else {
        cost
    }
}

/// The advantages the weights exponentiate: Q_R - lambda * Psi.
pub fn advantages(q_reward: &[f64], psi: &[f64], lambda: f64) -> Vec<f64> {
    q_reward.iter().zip(psi).map(|(q, p)| q - lambda * p).collect()
}

/// Eq (9)-(10): w_i = exp(A_i / eta) / sum_j exp(A_j / eta) (the prior's density cancels
/// because the candidates were drawn from it).
pub fn posterior_weights(adv: &[f64], eta: f64) -> Vec<f64> {
    let m = adv.iter().cloned().fold(f64::MIN, f64::max);
    let e: Vec<f64> = adv.iter().map(|a| ((a - m) / eta).exp()).collect();
    let z: f64 = e.iter().sum();
    e.into_iter().map(|x| x / z).collect()
}

/// The MPO dual g(eta) = eta * eps_KL + eta * log mean_i exp(A_i / eta). The agent minimises it
/// through its derivatives ([`fit_eta`]); only the tests evaluate it, to check that minimum.
#[cfg(test)]
pub fn eta_dual(adv: &[f64], eta: f64, eps_kl: f64) -> f64 {
    let m = adv.iter().cloned().fold(f64::MIN, f64::max);
    let mean: f64 = adv.iter().map(|a| ((a - m) / eta).exp()).sum::<f64>() / adv.len() as f64;
    eta * eps_kl + m + eta * mean.ln()
}

/// Minimises the dual over eta > 0 with `steps` Newton steps on log eta, from `eta0`:
/// g'(eta) = eps + log mean exp(A/eta) - E_w[A]/eta, g''(eta) = Var_w[A] / eta^3.
pub fn fit_eta(adv: &[f64], eta0: f64, eps_kl: f64, steps: usize) -> f64 {
    fit_eta_batch(&[adv], eta0, eps_kl, steps)
}

/// Where to start one state's eta fit: the small-KL solution std(A) / sqrt(2 eps_KL) (the
/// weights' KL to uniform is about Var(A) / (2 eta^2) for eta well above the spread), or
/// `fallback` when the advantages do not spread.
pub fn eta_start(adv: &[f64], eps_kl: f64, fallback: f64) -> f64 {
    let n = adv.len().max(1) as f64;
    let mean = adv.iter().sum::<f64>() / n;
    let sd = (adv.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / n).sqrt();
    if sd > 1e-12 {
        sd / (2.0 * eps_kl).sqrt()
    } else {
        fallback
    }
}

/// The dual over a batch of states sharing one temperature (MPO's E-step over a batch):
/// g(eta) = eta * eps_KL + mean_s eta * log mean_i exp(A_si / eta). Tests only, as [`eta_dual`].
#[cfg(test)]
pub fn eta_dual_batch(adv: &[&[f64]], eta: f64, eps_kl: f64) -> f64 {
    eps_kl * eta + adv.iter().map(|a| eta_dual(a, eta, 0.0)).sum::<f64>() / adv.len() as f64
}

/// [`fit_eta`] on the batch dual [`eta_dual_batch`]: the derivatives are the per-state ones
/// averaged over the states.
pub fn fit_eta_batch(adv: &[&[f64]], eta0: f64, eps_kl: f64, steps: usize) -> f64 {
    let mut log_eta = eta0.clamp(1e-3, 1e3).ln();
    let ns = adv.len().max(1) as f64;
    for _ in 0..steps {
        let eta = log_eta.exp();
        let (mut g1, mut g2) = (eps_kl, 0.0);
        for a in adv {
            let w = posterior_weights(a, eta);
            let m = a.iter().cloned().fold(f64::MIN, f64::max);
            let lme = m / eta + (a.iter().map(|x| ((x - m) / eta).exp()).sum::<f64>() / a.len() as f64).ln();
            let ew: f64 = w.iter().zip(a.iter()).map(|(w, x)| w * x).sum();
            let var: f64 = w.iter().zip(a.iter()).map(|(w, x)| w * (x - ew).powi(2)).sum();
            g1 += (lme - ew / eta) / ns;
            g2 += var / eta.powi(3) / ns;
        }
        // In log space: d/dlog = eta g1, d2/dlog2 = eta g1 + eta^2 g2.
        let (d1, d2) = (eta * g1, eta * g1 + eta * eta * g2);
        let step = if d2 > 1e-12 { d1 / d2 } else { d1.signum() * 0.5 };
        log_eta = (log_eta - step.clamp(-1.0, 1.0)).clamp(1e-3f64.ln(), 1e3f64.ln());
    }
    log_eta.exp()
}

/// Projected dual ascent: lambda <- max(0, lambda + lr (E_q[Psi] - eps_F)).
pub fn update_lambda(lambda: f64, expected_psi: f64, eps_fear: f64, lr: f64) -> f64 {
    (lambda + lr * (expected_psi - eps_fear)).max(0.0)
}

/// The largest lambda [`solve_lambda`] returns: where no lambda meets the bound (every
/// candidate's Psi above eps_F), the weights at this lambda sit on the least-feared candidates
/// (a Psi gap of 1e-2 outweighs a Q_R gap of 10: 1e4 x 1e-2 = 100), whatever their Q_R.
pub const LAMBDA_MAX: f64 = 1e4;

/// E_q[Psi] under the weights of eq (9)-(10) at multiplier `lambda`.
fn expected_psi(q_reward: &[f64], psi: &[f64], lambda: f64, eta: f64) -> f64 {
    let w = posterior_weights(&advantages(q_reward, psi, lambda), eta);
    w.iter().zip(psi).map(|(w, p)| w * p).sum()
}

/// Eq (7)'s fear constraint solved at one state (`AgentConfig::lambda_per_state`): the lambda
/// minimising the dual g(lambda) = lambda eps_F + eta log mean_i exp((Q_R,i - lambda Psi_i) /
/// eta) over lambda >= 0 at a fixed eta. g is convex with g'(lambda) = eps_F - E_q[Psi], and
/// E_q[Psi] falls as lambda grows (its derivative is -Var_q[Psi] / eta), so: 0 when the
/// constraint already holds at lambda = 0; else the lambda where E_q[Psi] = eps_F (bisection
/// on log lambda); [`LAMBDA_MAX`] when even that cannot bring E_q[Psi] down to eps_F.
pub fn solve_lambda(q_reward: &[f64], psi: &[f64], eta: f64, eps_fear: f64) -> f64 {
    if expected_psi(q_reward, psi, 0.0, eta) <= eps_fear {
        return 0.0;
    }
    if expected_psi(q_reward, psi, LAMBDA_MAX, eta) > eps_fear {
        return LAMBDA_MAX;
    }
    // E_q[Psi] > eps_F at lo, <= eps_F at hi.
    let (mut lo, mut hi) = (1e-6f64.ln(), LAMBDA_MAX.ln());
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if expected_psi(q_reward, psi, mid.exp(), eta) > eps_fear {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi.exp()
}

/// Entropy of the weights, nats (log N_c for uniform weights).
pub fn weight_entropy(w: &[f64]) -> f64 {
    -w.iter().filter(|x| **x > 0.0).map(|x| x * x.ln()).sum::<f64>()
}

/// What the E-step saw at one state (docs/learning.md, review 18's finding 1): whether its
/// candidates' values carry a signal above the reward critics' own disagreement, and which way
/// the weights move the accelerate command. Recorded for the current state of every long-term
/// step (the steps table's `q_spread`, `q_disagreement`, `q_accel_slope`, `accel_shift`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EStepSignal {
    /// The std over the candidates of the critics' mean Q_R (what eq (9) exponentiates while
    /// lambda is 0; Q_R - lambda Psi otherwise).
    pub q_spread: f64,
    /// The mean over the candidates of the std over the reward critics of Q_R (the noise the
    /// signal must beat).
    pub q_disagreement: f64,
    /// The least-squares slope of the mean Q_R on the candidates' accelerate command, per unit
    /// of command: negative where the critics value braking above accelerating.
    pub q_accel_slope: f64,
    /// E_w[a_v] - mean_i a_v: how far the posterior moves the accelerate command from the
    /// candidates' mean (negative: towards braking).
    pub accel_shift: f64,
}

/// [`EStepSignal`] of one state from each reward critic's values of its candidates
/// (`members[k][i]`), the candidates' accelerate commands and their weights.
pub fn e_step_signal(members: &[Vec<f64>], accel: &[f64], w: &[f64]) -> EStepSignal {
    let n = accel.len();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let std = |v: &[f64]| {
        let m = mean(v);
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len().max(1) as f64).sqrt()
    };
    let q: Vec<f64> = (0..n).map(|i| mean(&members.iter().map(|m| m[i]).collect::<Vec<_>>())).collect();
    let disagreement =
        mean(&(0..n).map(|i| std(&members.iter().map(|m| m[i]).collect::<Vec<_>>())).collect::<Vec<_>>());
    let (qm, am) = (mean(&q), mean(accel));
    let cov: f64 = q.iter().zip(accel).map(|(q, a)| (q - qm) * (a - am)).sum();
    let var_a: f64 = accel.iter().map(|a| (a - am).powi(2)).sum();
    let slope = if var_a > 1e-12 { cov / var_a } else { 0.0 };
    let shifted: f64 = w.iter().zip(accel).map(|(w, a)| w * a).sum();
    EStepSignal { q_spread: std(&q), q_disagreement: disagreement, q_accel_slope: slope, accel_shift: shifted - am }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_e_step_signal_by_hand() {
        // Two critics, three candidates with accelerate commands -1, 0, 1.
        // Critic 1: [2, 1, 0]; critic 2: [4, 1, 2]. Means [3, 1, 1]: their mean 5/3, std
        // sqrt(((4/3)^2 + 2 (2/3)^2) / 3) = sqrt(8/9) = 0.942809.
        // Per candidate the critics' std: |2-4|/2 = 1, 0, |0-2|/2 = 1: mean 2/3.
        // Slope: cov = sum (q - 5/3)(a - 0) = (4/3)(-1) + (-2/3)(1) = -2, var = 2: -1 (the
        // critics prefer braking by 1 per unit of command).
        // Weights [0.5, 0.25, 0.25]: E_w[a] = -0.25, the candidates' mean 0: shift -0.25.
        let members = vec![vec![2.0, 1.0, 0.0], vec![4.0, 1.0, 2.0]];
        let s = e_step_signal(&members, &[-1.0, 0.0, 1.0], &[0.5, 0.25, 0.25]);
        assert!((s.q_spread - (8.0f64 / 9.0).sqrt()).abs() < 1e-12, "{s:?}");
        assert!((s.q_disagreement - 2.0 / 3.0).abs() < 1e-12, "{s:?}");
        assert!((s.q_accel_slope + 1.0).abs() < 1e-12, "{s:?}");
        assert!((s.accel_shift + 0.25).abs() < 1e-12, "{s:?}");
        // Candidates all at one command: no slope to fit, 0.
        assert_eq!(e_step_signal(&members, &[0.5; 3], &[0.5, 0.25, 0.25]).q_accel_slope, 0.0);
    }

    #[test]
    fn a_per_state_eta_gives_every_state_the_trust_regions_kl() {
        // Two states whose advantages differ in scale only: [1, 0, 0, 0] and [0.05, 0, 0, 0].
        // Each state's own eta solves its own dual, so eta scales with the spread (20x here)
        // and both states' weights sit at the same KL to uniform, near eps 0.1. One shared eta
        // spends the budget on the wide state: the narrow state's weights stay almost uniform.
        let (wide, narrow) = ([1.0, 0.0, 0.0, 0.0], [0.05, 0.0, 0.0, 0.0]);
        let kl = |w: &[f64]| w.iter().map(|w| w * (w * 4.0).ln()).sum::<f64>();
        let (e1, e2) = (fit_eta(&wide, 1.0, 0.1, 30), fit_eta(&narrow, 1.0, 0.1, 30));
        assert!((e1 / e2 - 20.0).abs() < 1e-6, "{e1} {e2}");
        let (k1, k2) = (kl(&posterior_weights(&wide, e1)), kl(&posterior_weights(&narrow, e2)));
        assert!((k1 - k2).abs() < 1e-9 && (k1 - 0.1).abs() < 0.02, "{k1} {k2}");
        let shared = fit_eta_batch(&[&wide, &narrow], 1.0, 0.1, 30);
        assert!(kl(&posterior_weights(&narrow, shared)) < 0.01 * k2, "{shared}");
        // At the agent's 5 Newton steps, started at the small-KL solution: std [1, 0, 0, 0] =
        // sqrt(3/16) = 0.433, / sqrt(0.2) = 0.968 (the solution is 1.08); 0.0484 for the narrow
        // one. Both reach their solutions, also with 40x and 1000x between the spreads, where a
        // shared warm start (the narrow state's eta for the wide one) stops far short.
        assert!((eta_start(&wide, 0.1, 9.0) - (3.0f64 / 16.0 / 0.2).sqrt()).abs() < 1e-12);
        assert_eq!(eta_start(&[0.3; 4], 0.1, 9.0), 9.0);
        for ratio in [20.0, 40.0, 1000.0] {
            let narrow: Vec<f64> = wide.iter().map(|a| a / ratio).collect();
            for a in [&wide[..], &narrow[..]] {
                let best = fit_eta(a, 1.0, 0.1, 60);
                let fit = fit_eta(a, eta_start(a, 0.1, 1.0), 0.1, 5);
                assert!((fit / best - 1.0).abs() < 1e-6, "ratio {ratio}: {fit} vs {best}");
            }
            let from_narrow = fit_eta(&wide, fit_eta(&narrow, 1.0, 0.1, 60), 0.1, 5);
            assert!((from_narrow / e1 - 1.0).abs() > 0.05 || ratio == 20.0, "ratio {ratio}: {from_narrow}");
        }
    }

    #[test]
    fn the_per_state_lambda_by_hand() {
        // Two candidates, Q_R = [1, 0], Psi = [0.5, 0], eta 1. At lambda 0 the weights are
        // e / (e + 1) = 0.731 and 0.269, so E_q[Psi] = 0.5 x 0.731 = 0.366.
        let (q, psi) = ([1.0, 0.0], [0.5, 0.0]);
        // eps_F 0.4 >= 0.366: the constraint holds, lambda 0.
        assert_eq!(solve_lambda(&q, &psi, 1.0, 0.4), 0.0);
        // eps_F 0.25: E_q[Psi] = 0.5 w_1 = 0.25 needs w_1 = 1/2, i.e. equal advantages,
        // 1 - 0.5 lambda = 0: lambda = 2.
        assert!((solve_lambda(&q, &psi, 1.0, 0.25) - 2.0).abs() < 1e-6);
        // At eta 0.5 the same equal advantages are needed: still 2 (eta scales both sides).
        assert!((solve_lambda(&q, &psi, 0.5, 0.25) - 2.0).abs() < 1e-6);
        // eps_F 0.1 needs w_1 = 0.2: exp((1 - 0.5 lambda) / eta) = 0.25, so
        // lambda = 2 (1 + eta ln 4): 4.7726 at eta 1, 3.3863 at eta 0.5.
        assert!((solve_lambda(&q, &psi, 1.0, 0.1) - 2.0 * (1.0 + 4f64.ln())).abs() < 1e-6);
        assert!((solve_lambda(&q, &psi, 0.5, 0.1) - 2.0 * (1.0 + 0.5 * 4f64.ln())).abs() < 1e-6);
        // Psi = [0.5, 0.3] with eps_F 0.2: no weights reach 0.2 (min Psi 0.3), so LAMBDA_MAX,
        // where the weight sits on the least-feared candidate.
        let psi2 = [0.5, 0.3];
        assert_eq!(solve_lambda(&q, &psi2, 1.0, 0.2), LAMBDA_MAX);
        let w = posterior_weights(&advantages(&q, &psi2, LAMBDA_MAX), 1.0);
        assert!(w[1] > 1.0 - 1e-9, "{w:?}");
    }

    #[test]
    fn psi_by_hand() {
        // Q_cost 20 with gamma 0.99 -> 0.2 per step; phi 0.5, Fear 0.6: 0.1 + 0.3 = 0.4.
        assert!((fear_cost(20.0, 0.6, 0.5, 0.99, true) - 0.4).abs() < 1e-12);
        assert!((fear_cost(20.0, 0.6, 0.5, 0.99, false) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn the_batch_dual_is_the_mean_of_the_states_duals() {
        // Two states: A = [1, 0] and [0, 0]. At eta = 1, eps 0.1: state 1's term is
        // log((e + 1) / 2) = 0.620115, state 2's is 0; g = 0.1 + (0.620115 + 0) / 2 = 0.410058.
        let (a, b) = ([1.0, 0.0], [0.0, 0.0]);
        assert!((eta_dual_batch(&[&a, &b], 1.0, 0.1) - 0.410058).abs() < 1e-6);
        // One state: the single-state fit. Two copies of one state: the same eta.
        let one = fit_eta(&a, 1.0, 0.1, 30);
        assert!((fit_eta_batch(&[&a, &a], 1.0, 0.1, 30) - one).abs() < 1e-9);
        // A state with no spread adds nothing to the KL, so the shared eta must be smaller
        // (sharper weights at the informative state): the minimiser of the batch dual.
        let shared = fit_eta_batch(&[&a, &b], 1.0, 0.1, 30);
        assert!(shared < one, "{shared} vs {one}");
        for d in [0.9, 1.1] {
            assert!(eta_dual_batch(&[&a, &b], shared * d, 0.1) > eta_dual_batch(&[&a, &b], shared, 0.1));
        }
    }

    #[test]
    fn weights_by_hand() {
        // A = [1, 0] - 2 * [0, 0.5] = [1, -1]; eta = 1: w = [e, e^-1] / (e + e^-1)
        // = [0.880797, 0.119203].
        let a = advantages(&[1.0, 0.0], &[0.0, 0.5], 2.0);
        assert_eq!(a, vec![1.0, -1.0]);
        let w = posterior_weights(&a, 1.0);
        assert!((w[0] - 0.880_797).abs() < 1e-6 && (w[1] - 0.119_203).abs() < 1e-6, "{w:?}");
        // Entropy: -(0.8808 ln 0.8808 + 0.1192 ln 0.1192) = 0.36533
        assert!((weight_entropy(&w) - 0.365_33).abs() < 1e-4);
        assert!((weight_entropy(&[0.25; 4]) - 4f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn eta_minimises_the_dual() {
        // Reference: a fine grid over eta in [0.01, 10] of g(eta) for A = [0, 1, 2, 5],
        // eps = 0.1; the Newton fit lands at the grid's minimum.
        let a = [0.0, 1.0, 2.0, 5.0];
        let (mut best, mut best_g) = (0.0, f64::MAX);
        let mut eta = 0.01;
        while eta < 10.0 {
            let g = eta_dual(&a, eta, 0.1);
            if g < best_g {
                best = eta;
                best_g = g;
            }
            eta += 0.001;
        }
        let fit = fit_eta(&a, 1.0, 0.1, 20);
        assert!((fit - best).abs() < 0.01, "fit {fit} grid {best}");
        // Its weights' KL to uniform is then close to eps (the active trust region).
        let w = posterior_weights(&a, fit);
        let kl: f64 = w.iter().map(|w| w * (w * 4.0).ln()).sum();
        assert!((kl - 0.1).abs() < 0.01, "{kl}");
    }

    #[test]
    fn lambda_rises_above_eps_and_stays_non_negative() {
        assert!((update_lambda(0.5, 0.4, 0.2, 0.1) - 0.52).abs() < 1e-12);
        assert_eq!(update_lambda(0.01, 0.0, 0.2, 0.1), 0.0);
    }
}
