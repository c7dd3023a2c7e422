//! Eq (3) and eq (4): the fear signal from an imagination's collision risk and state deviation,
//! and the norepinephrine / serotonin signals with the gate g_PFC. Pure functions on numbers;
//! the tensor versions used for training eq (17) live in `losses`.

/// Eq (3): Fear = beta * p_col + (1 - beta) * squash(sigma), with p_col and sigma the means
/// over the K members and the L imagined steps (the paper's sum, divided by K L so Fear stays
/// in [0, 1]) and squash(x) = x / (1 + x) mapping the non-negative state deviation into [0, 1).
pub fn fear_signal(p_col_mean: f64, sigma_mean: f64, beta: f64) -> f64 {
    let deviation = sigma_mean.max(0.0) / (1.0 + sigma_mean.max(0.0));
    (beta * p_col_mean.clamp(0.0, 1.0) + (1.0 - beta) * deviation).clamp(0.0, 1.0)
}

/// The parameters of eq (4), all trainable by eq (17): the signals' decay and gain (eta, gamma)
/// and the gate's weights and bias (W_5HT, W_NE, bias). With W fixed at 1 and bias 0 the gate
/// lies in (0.27, 0.73) and its threshold in Fear is fixed by eta and gamma alone; trainable W and
/// bias let eq (17) move the threshold and sharpen the switch (Fig 11(b)'s g_PFC near 1.0 needs
/// weights above 1).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GateParams {
    pub eta_ne: f64,
    pub gamma_ne: f64,
    pub eta_5ht: f64,
    pub gamma_5ht: f64,
    pub w_5ht: f64,
    pub w_ne: f64,
    pub bias: f64,
}

/// The NE and 5-HT signals; both start at 0.5 at an episode's start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Signals {
    pub ne: f64,
    pub serotonin: f64,
}

impl Default for Signals {
    fn default() -> Self {
        Signals { ne: 0.5, serotonin: 0.5 }
    }
}

pub fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// Eq (4): one step of the signal recursion and the gate.
/// NE_t = eta_NE NE_{t-1} + gamma_NE Fear; 5HT_t = eta_5HT 5HT_{t-1} + gamma_5HT (1 - Fear);
/// g = sigmoid(W_5HT 5HT_t - W_NE NE_t + bias). g > 0.5 selects the long-term policy.
pub fn gate_step(p: &GateParams, prev: Signals, fear: f64) -> (Signals, f64) {
    let ne = p.eta_ne * prev.ne + p.gamma_ne * fear;
    let serotonin = p.eta_5ht * prev.serotonin + p.gamma_5ht * (1.0 - fear);
    (Signals { ne, serotonin }, sigmoid(p.w_5ht * serotonin - p.w_ne * ne + p.bias))
}

/// The signals after running eq (4) from 0.5 over `fears` (an episode's stored Fear values
/// before a training window, so eq (17) can start its window mid-episode).
pub fn signals_after(p: &GateParams, fears: impl Iterator<Item = f64>) -> Signals {
    fears.fold(Signals::default(), |s, f| gate_step(p, s, f).0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fear_mixes_collision_risk_and_squashed_deviation() {
        // p = 0.4, sigma = 1 -> squash = 0.5; beta = 0.5: 0.2 + 0.25 = 0.45.
        assert!((fear_signal(0.4, 1.0, 0.5) - 0.45).abs() < 1e-12);
        assert!((fear_signal(0.4, 1.0, 1.0) - 0.4).abs() < 1e-12); // combo 3
        assert!((fear_signal(0.4, 3.0, 0.0) - 0.75).abs() < 1e-12); // combo 2: 3 / 4
    }

    #[test]
    fn gate_recursion_by_hand() {
        let p =
            GateParams { eta_ne: 0.9, gamma_ne: 0.1, eta_5ht: 0.9, gamma_5ht: 0.1, w_5ht: 1.0, w_ne: 1.0, bias: 0.0 };
        // From 0.5 / 0.5 with Fear 0.8: NE = 0.45 + 0.08 = 0.53, 5HT = 0.45 + 0.02 = 0.47,
        // g = sigmoid(-0.06) = 1 / (1 + e^0.06) = 0.4850044...
        let (s, g) = gate_step(&p, Signals::default(), 0.8);
        assert!((s.ne - 0.53).abs() < 1e-12 && (s.serotonin - 0.47).abs() < 1e-12);
        assert!((g - 0.485_004_5).abs() < 1e-6, "{g}");
        // A second calm step (Fear 0.1): NE = 0.477 + 0.01 = 0.487, 5HT = 0.423 + 0.09 = 0.513,
        // g = sigmoid(0.026) = 0.506499...
        let (s2, g2) = gate_step(&p, s, 0.1);
        assert!((s2.ne - 0.487).abs() < 1e-12 && (s2.serotonin - 0.513).abs() < 1e-12);
        assert!((g2 - 0.506_499_6).abs() < 1e-6, "{g2}");
        // signals_after replays the same two steps.
        assert_eq!(signals_after(&p, [0.8, 0.1].into_iter()), s2);
        // Trainable weights and bias: W_5HT 4, W_NE 4, bias -1 at the same signals:
        // 4 * 0.513 - 4 * 0.487 - 1 = -0.896, g = 1 / (1 + e^0.896) = 0.289873...
        let sharp = GateParams { w_5ht: 4.0, w_ne: 4.0, bias: -1.0, ..p };
        let (_, g3) = gate_step(&sharp, s, 0.1);
        assert!((g3 - 0.289_873).abs() < 1e-5, "{g3}");
    }
}
