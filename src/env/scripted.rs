//! Scripted driving policies for checking scenes and for comparisons: a constant action, a
//! seeded uniform-random one, an IDM driver that follows its leader and yields to vehicles
//! whose predicted TTC is short, and a cautious IDM driver that also waits for any vehicle
//! approaching from the front half (oncoming traffic included) to pass.

use crate::env::{Action, Observation};

pub use crate::rng::Rng as SplitMix64;

/// IDM parameters of the cautious driver.
#[derive(Debug, Clone)]
pub struct Idm {
    /// Desired time headway, s.
    pub headway: f64,
    /// Minimum gap, m.
    pub min_gap: f64,
    /// Acceleration and comfortable braking, m/s^2.
    pub accel: f64,
    pub decel: f64,
    /// Fraction of the speed limit to cruise at.
    pub speed_factor: f64,
    /// Yield to a front-half vehicle whose predicted TTC is below this, s.
    pub yield_ttc: f64,
    /// Within `junction_zone` m of a junction, also yield to any front-half vehicle within
    /// `yield_radius` m that approaches with a line-of-sight TTC below `yield_ttc` (oncoming
    /// traffic included): the cautious driver that waits for a clear gap before crossing.
    pub yield_oncoming: bool,
    pub yield_radius: f64,
    pub junction_zone: f64,
}

impl Default for Idm {
    fn default() -> Self {
        Idm {
            headway: 1.5,
            min_gap: 4.0,
            accel: 2.0,
            decel: 3.0,
            speed_factor: 0.8,
            yield_ttc: 5.0,
            yield_oncoming: false,
            yield_radius: 40.0,
            junction_zone: 25.0,
        }
    }
}

impl Idm {
    /// IDM acceleration (m/s^2) behind a leader at `gap` closing at `closing`.
    pub fn acceleration(&self, speed: f64, desired: f64, leader: Option<(f64, f64)>) -> f64 {
        let free = 1.0 - (speed / desired.max(0.1)).powi(4);
        let interaction = match leader {
            Some((gap, closing)) => {
                let s_star =
                    self.min_gap + speed * self.headway + speed * closing / (2.0 * (self.accel * self.decel).sqrt());
                (s_star.max(0.0) / gap.max(0.1)).powi(2)
            }
            None => 0.0,
        };
        self.accel * (free - interaction)
    }

    fn leader(&self, obs: &Observation) -> Option<(f64, f64)> {
        let (ns, ego_speed) = (&obs.neighbours, obs.ego_speed);
        let at_junction = !obs.in_junction && obs.to_junction < self.junction_zone;
        // A same-direction vehicle ahead in our lane leads; any front-half vehicle whose
        // predicted TTC is below `yield_ttc` is yielded to as if it led.
        let mut best: Option<(f64, f64)> = None;
        for (i, n) in ns.iter().enumerate().take(3) {
            if n.id.is_none() {
                continue;
            }
            let in_lane =
                i == 1 && n.rel_heading.abs() < std::f64::consts::FRAC_PI_2 && (n.dist * n.bearing.sin()).abs() < 2.5;
            // The neighbour's own speed towards us (our share of the closing speed removed):
            // a vehicle waiting at the junction is not yielded to.
            let own_approach = n.closing_speed - ego_speed * n.bearing.cos();
            let oncoming = self.yield_oncoming
                && at_junction
                && n.dist < self.yield_radius
                && own_approach > 1.0
                && crate::env::observation::line_of_sight_ttc(n.dist, own_approach) < self.yield_ttc;
            let relevant = in_lane || oncoming || n.ttc < self.yield_ttc;
            if relevant && best.is_none_or(|(g, _)| n.dist < g) {
                best = Some((n.dist, n.closing_speed.max(0.0)));
            }
        }
        best
    }
}

/// The scripted policies of `brainsad scene rollout --policy`.
#[derive(Debug, Clone)]
pub enum Scripted {
    Constant(Action),
    Random(SplitMix64),
    Idm { idm: Idm, max_accel: f64, max_brake: f64 },
}

impl Scripted {
    /// The scripted drivers' method names in a spec (`scripted-<name>`).
    pub const METHODS: [&'static str; 3] = ["scripted-idm", "scripted-cautious", "scripted-full-throttle"];

    /// The driver a spec's `scripted-<name>` method names (see [`Scripted::METHODS`]):
    /// `full-throttle` is the trivial reference (steer 0, accelerate 1, blind to the traffic).
    pub fn named(name: &str, env: &dyn crate::env::Environment) -> Option<Self> {
        match name {
            "idm" => Some(Scripted::idm(env, false)),
            "cautious" => Some(Scripted::idm(env, true)),
            "full-throttle" => Some(Scripted::Constant([0.0, 1.0])),
            _ => None,
        }
    }

    /// The IDM driver for `env`'s ego: `cautious` also waits for oncoming traffic near a
    /// junction (`scripted-cautious`); otherwise it follows and yields (`scripted-idm`).
    pub fn idm(env: &dyn crate::env::Environment, cautious: bool) -> Self {
        Scripted::Idm {
            idm: Idm { yield_oncoming: cautious, ..Idm::default() },
            max_accel: env.max_accel(),
            max_brake: env.max_brake(),
        }
    }

    pub fn act(&mut self, obs: &Observation) -> Action {
        match self {
            Scripted::Constant(a) => *a,
            Scripted::Random(rng) => [rng.symmetric(), rng.symmetric()],
            Scripted::Idm { idm, max_accel, max_brake } => {
                let desired = idm.speed_factor * obs.speed_limit;
                let a = idm.acceleration(obs.ego_speed, desired, idm.leader(obs));
                let norm = if a >= 0.0 { a / *max_accel } else { a / *max_brake };
                [0.0, norm.clamp(-1.0, 1.0) as f32]
            }
        }
    }
}

/// A scripted driver in the episode loop: it acts and never learns.
impl crate::episode::Policy for Scripted {
    fn act(
        &mut self,
        obs: &Observation,
        _limits: &crate::episode::EgoLimits,
    ) -> crate::Result<crate::episode::Decision> {
        Ok(crate::episode::Decision::action(Scripted::act(self, obs)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn idm_free_road_and_standstill_leader() {
        let idm = Idm::default();
        // Free road at half the desired speed: 2 * (1 - 0.5^4) = 1.875.
        assert!((idm.acceleration(5.0, 10.0, None) - 1.875).abs() < 1e-12);
        // Stopped at the desired gap behind a stopped leader: s* = 4 = gap: 2 * (1 - 0 - 1) = -2... at v=0, free = 1.
        assert!((idm.acceleration(0.0, 10.0, Some((4.0, 0.0))) - 0.0).abs() < 1e-12);
    }
}
