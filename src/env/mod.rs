//! The environment interface the agent and the rollouts talk to, and the values a step returns:
//! observation (eq 1 plus the physical neighbour data eq 12 needs), reward, cost, the ending,
//! and a per-step info record. [`sumo_env::SumoEnv`] implements it against SUMO ([`sumo`]
//! finds or installs it), with the observation of [`observation`], the reward and cost of
//! [`reward`], the lanes of [`network`], the shapes of [`geometry`] and the sudden vehicles
//! the ego's approach releases ([`release`]); [`scripted`] holds the scripted drivers.

pub mod geometry;
pub(crate) mod network;
pub mod observation;
pub mod release;
pub mod reward;
pub mod scripted;
pub mod sumo;
pub mod sumo_env;

use crate::env::geometry::Pose;
use crate::env::observation::{Neighbour, N_SECTORS, OBS_DIM};
pub use crate::env::reward::Ending;
use crate::error::Result;

/// Action = (steer, vertical acceleration), each in [-1, 1]. Steer: negative = left.
pub type Action = [f32; 2];

#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// The normalised state of eq (1).
    pub state: [f32; OBS_DIM],
    /// The sector neighbours in physical units (eq 12 reads distance and closing speed).
    pub neighbours: [Neighbour; N_SECTORS],
    /// Ego speed, m/s.
    pub ego_speed: f64,
    /// Speed limit at the ego, m/s.
    pub speed_limit: f64,
    /// Distance to the end of the ego's lane (the next junction), m; 0 inside a junction.
    pub to_junction: f64,
    /// Is the ego inside a junction (on an internal lane)?
    pub in_junction: bool,
}

/// What a step records beyond the observation.
#[derive(Debug, Clone, PartialEq)]
pub struct StepInfo {
    /// Simulation time, s.
    pub time: f64,
    /// Ego centre, heading (rad, 0 = east, ccw), speed (m/s), acceleration (m/s^2).
    pub ego: Pose,
    pub ego_accel: f64,
    pub speed_limit: f64,
    /// Lateral offset of the ego's centre from the road's centre line, m (positive = left).
    pub lateral_offset: f64,
    /// Per sector: the neighbour (distance, closing speed; TTC via `Neighbour::ttc`).
    pub neighbours: [Neighbour; N_SECTORS],
    /// Minimum predicted TTC over every vehicle within the sensing radius, s (infinite when
    /// none would touch the ego within the TTC horizon).
    pub min_ttc: f64,
    pub collision: bool,
    /// Route progress this step and in all, m.
    pub progress: f64,
    pub route_done: f64,
    pub route_length: f64,
    /// Commands SUMO refused this step (they do not stop the step).
    pub refused: Vec<String>,
    /// Pose of every vehicle in the scene (ego included), when recorded.
    pub poses: Vec<(String, Pose)>,
}

#[derive(Debug, Clone)]
pub struct Transition {
    pub obs: Observation,
    pub reward: f64,
    pub cost: f64,
    pub ending: Option<Ending>,
    pub info: StepInfo,
}

/// An episodic driving environment.
pub trait Environment {
    /// Starts a new episode with `seed`.
    fn reset(&mut self, seed: u64) -> Result<Observation>;
    /// Applies one action for one step ([`Environment::step_length`]).
    fn step(&mut self, action: Action) -> Result<Transition>;
    /// Simulated seconds of one step: 0.1 (the paper), or its multiple under the spec's
    /// `action_repeat`.
    fn step_length(&self) -> f64 {
        sumo_env::DT
    }
    /// The ego's maximum braking, m/s^2 (positive), which normalises eq (15)'s bound.
    fn max_brake(&self) -> f64;
    /// The ego's maximum acceleration, m/s^2.
    fn max_accel(&self) -> f64;
    /// Step cap of an episode.
    fn max_steps(&self) -> u32;
}
