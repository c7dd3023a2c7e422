//! A tiny synthetic environment for the agent's learning tests (a test fixture only: results
//! always come from SUMO). A car on a straight road starts at 0 m at 5 m/s and must reach 80 m
//! within 20 s; in half of the episodes (by seed) a stopped obstacle stands at 50 m for the first
//! 12 s, and touching it is a collision. Steer moves the car sideways as in SUMO (-steer x 1.5
//! m/s) on a 3.2 m road; as in the SUMO environment, the body is held at the road's edge and
//! 10 steps in a row pushing past it leave the road. The observation has the real
//! environment's layout: the obstacle in the front sector, the other sectors empty, ego speed
//! and heading, and the lateral position on the road.
//!
//! No obstacle-blind policy succeeds in more than half of the episodes: any constant vertical
//! action either reaches the obstacle before 12 s or the goal after 20 s (from 5 m/s, reaching
//! 80 m by 20 s needs an acceleration above -0.1 m/s^2, which passes 46 m at 7.5 s), so an
//! agent above 50% must brake for the obstacle and go again; and a saturated steer leaves the
//! road within 15 steps.

use brainsad::env::geometry::Pose;
use brainsad::env::observation::{Neighbour, RoadPosition, OBS_DIM, SPEED_SCALE};
use brainsad::env::reward;
use brainsad::env::{Action, Ending, Environment, Observation, StepInfo, Transition};
use brainsad::rng::Rng;

pub const GOAL: f64 = 80.0;
pub const OBSTACLE_AT: f64 = 50.0;
pub const OBSTACLE_FOR: f64 = 12.0;
pub const RADIUS: f64 = 50.0;
/// Half the road's width (one 3.2 m lane), m; the car's body (1.8 m wide) stays within it.
pub const HALF_ROAD: f64 = 1.6;
const WIDTH: f64 = 1.8;
/// As in the SUMO environment: a steer that would push the body past the edge is held at the
/// edge, and 10 such steps in a row leave the road.
const OFF_ROAD_PUSH_STEPS: u32 = 10;
const CAR: f64 = 4.0;

pub struct ToyEnv {
    x: f64,
    /// Lateral offset from the centre line, m (positive = left).
    y: f64,
    /// Consecutive steps the steer pushed past the edge.
    push: u32,
    v: f64,
    t: f64,
    steps: u32,
    obstacle: bool,
}

impl ToyEnv {
    pub fn new() -> Self {
        ToyEnv { x: 0.0, y: 0.0, push: 0, v: 5.0, t: 0.0, steps: 0, obstacle: false }
    }
    fn gap(&self) -> Option<f64> {
        (self.obstacle && self.t < OBSTACLE_FOR).then_some(OBSTACLE_AT - self.x - CAR)
    }
    fn observe(&self) -> Observation {
        let mut neighbours: [Neighbour; 6] = std::array::from_fn(|i| Neighbour::empty(i, RADIUS));
        if let Some(gap) = self.gap().filter(|g| *g <= RADIUS) {
            neighbours[1] = Neighbour {
                id: Some("obstacle".into()),
                dist: gap.max(0.0),
                bearing: 0.0,
                closing_speed: self.v,
                rel_heading: 0.0,
                ttc: brainsad::env::observation::line_of_sight_ttc(gap.max(0.0), self.v),
            };
        }
        let ego = Pose { x: self.x, y: self.y, heading: 0.0, length: CAR, width: 1.8, speed: self.v };
        let road =
            RoadPosition { lateral: self.y / (HALF_ROAD - 0.5 * WIDTH), speed_limit: 15.0, to_junction: f64::INFINITY };
        let state = brainsad::env::observation::state_vector(&neighbours, &ego, RADIUS, road);
        assert_eq!(state.len(), OBS_DIM);
        let _ = SPEED_SCALE;
        Observation {
            state,
            neighbours,
            ego_speed: self.v,
            speed_limit: 15.0,
            to_junction: f64::INFINITY,
            in_junction: false,
        }
    }
}

impl Environment for ToyEnv {
    fn reset(&mut self, seed: u64) -> brainsad::Result<Observation> {
        let mut rng = Rng::new(seed);
        *self = ToyEnv { obstacle: rng.uniform() < 0.5, ..ToyEnv::new() };
        Ok(self.observe())
    }
    fn step(&mut self, action: Action) -> brainsad::Result<Transition> {
        let a = action[1].clamp(-1.0, 1.0) as f64;
        let y = self.y - action[0].clamp(-1.0, 1.0) as f64 * 1.5 * 0.1;
        let edge = HALF_ROAD - 0.5 * WIDTH;
        self.push = if y.abs() > edge { self.push + 1 } else { 0 };
        self.y = y.clamp(-edge, edge);
        let accel = if a >= 0.0 { 3.0 * a } else { 6.0 * a };
        let x0 = self.x;
        self.v = (self.v + accel * 0.1).clamp(0.0, 15.0);
        self.x += self.v * 0.1;
        self.t += 0.1;
        self.steps += 1;
        let collision = self.gap().is_some_and(|g| g <= 0.0);
        let ending = if collision {
            Some(Ending::Collision)
        } else if self.push >= OFF_ROAD_PUSH_STEPS {
            Some(Ending::OffRoad)
        } else if self.x >= GOAL {
            Some(Ending::Success)
        } else if self.steps >= 200 {
            Some(Ending::Timeout)
        } else {
            None
        };
        let obs = self.observe();
        let min_ttc = obs.neighbours[1].ttc;
        let progress = (self.x.min(GOAL) - x0).max(0.0);
        let info = StepInfo {
            time: self.t,
            ego: Pose { x: self.x, y: self.y, heading: 0.0, length: CAR, width: 1.8, speed: self.v },
            ego_accel: accel,
            speed_limit: 15.0,
            lateral_offset: self.y,
            neighbours: obs.neighbours.clone(),
            min_ttc,
            collision,
            progress,
            route_done: self.x.min(GOAL),
            route_length: GOAL,
            refused: Vec::new(),
            poses: Vec::new(),
        };
        Ok(Transition {
            reward: reward::reward(progress, GOAL, self.v, 15.0, self.push > 0, ending),
            cost: reward::cost(min_ttc, ending.is_some_and(|e| e.is_crash())),
            obs,
            ending,
            info,
        })
    }
    fn max_brake(&self) -> f64 {
        6.0
    }
    fn max_accel(&self) -> f64 {
        3.0
    }
    fn max_steps(&self) -> u32 {
        200
    }
}
