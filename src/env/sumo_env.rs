//! The SUMO driving environment: one SUMO process per environment, reloaded through TraCI load
//! on every reset (no process restart), and one TCP round trip per step: the speed and lateral
//! commands and the simulationStep travel in one message, and the reply carries the
//! subscriptions (the simulation's arrivals and collisions, the ego's variables, every vehicle
//! within the sensing radius of the ego, and optionally every vehicle of the scene).
//!
//! Each step it also predicts, for every vehicle within the sensing radius, the time to
//! collision with the ego along both vehicles' lanes ahead (their routes, fetched once per
//! vehicle inside the step's message) through the junction.

use std::collections::HashMap;
use std::path::Path;

use traci::ids::*;
use traci::{Batch, Client, ContextResult, Response, SubscriptionResult, VariableResult, VehicleState};

/// The TraCI response ids of the subscriptions read back every step: the simulation's
/// variables (0xeb), a vehicle's variables (0xe4) and the ego's context (0x94).
const SIMULATION_VARIABLES: u8 = response_of(subscribe_variable_cmd(DOM_SIMULATION));
const VEHICLE_VARIABLES: u8 = response_of(subscribe_variable_cmd(DOM_VEHICLE));
const VEHICLE_CONTEXT: u8 = response_of(subscribe_context_cmd(DOM_VEHICLE));

use crate::env::geometry::{boxes_overlap, Pose};
use crate::env::network::Network;
use crate::env::observation::{sectors, state_vector, within_radius, RoadPosition, Track, TtcPredictor, TTC_HORIZON};
use crate::env::release::Releases;
use crate::env::reward;
use crate::env::sumo::Sumo;
use crate::env::{Action, Ending, Environment, Observation, StepInfo, Transition};
use crate::error::{Error, Result};
use crate::scene::prepare::{EgoSource, PreparedScene};

/// Step length, s.
pub const DT: f64 = 0.1;
/// Tolerance beyond the road's edge before the ego counts as off the road, m. SUMO's sublane
/// model never moves a vehicle past its edge's outer lane border, so the check is on the
/// *commanded* lateral target: a steer that would put the body past the edge ends the episode.
pub const OFF_ROAD_MARGIN: f64 = 0.0;
/// Steps in a row a steer may push past the road's edge before the ego counts as off the road
/// (1 s): a brief push is held at the edge, a sustained one leaves the drivable area.
pub const OFF_ROAD_PUSH_STEPS: u32 = 10;
/// Speed mode of the ego: every SUMO check off (bit 5 only), so the agent, not SUMO, must avoid
/// collisions; the action's own scaling keeps the physical limits.
pub const EGO_SPEED_MODE: i32 = 32;
/// Speed mode of a released sudden vehicle (`env::release`): bit 0 only, the safe speed
/// towards leaders, so it holds its set speed through the junction.
pub const RELEASED_SPEED_MODE: i32 = 0;
/// The ego's lateral limits in SUMO (maxSpeedLat, lcMaxSpeedLatStanding) are set to this
/// multiple of the action's lateral speed, and its lateral acceleration (lcAccelLat) so that
/// the lateral speed can reverse within one step: SUMO then realises each step's sideways
/// command, `-steer * lat_speed * DT`, exactly within that step.
pub const LAT_LIMIT_FACTOR: f64 = 2.0;
const EGO_VARS: &[u8] = &[
    VAR_POSITION,
    VAR_ANGLE,
    VAR_SPEED,
    VAR_LENGTH,
    VAR_WIDTH,
    VAR_ACCELERATION,
    VAR_LANE_ID,
    VAR_LATERAL_LANE_POSITION,
    VAR_ALLOWED_SPEED,
    VAR_DISTANCE,
    VAR_LANEPOSITION,
];
/// Seconds after its depart time (or its flow's end) within which the ego must have departed:
/// SUMO inserts a vehicle within `--max-depart-delay` (1 s) or drops it.
pub const EGO_DEPART_GRACE: f64 = 5.0;
/// How long to wait for an ego whose depart time is not known (e.g. `triggered`), s.
const UNKNOWN_DEPART_DEADLINE: f64 = 3600.0;
/// Every vehicle of the context subscription: its pose and motion, and where it is on its lane
/// (for its predicted path).
const CONTEXT_VARS: &[u8] = &[VAR_POSITION, VAR_ANGLE, VAR_SPEED, VAR_LENGTH, VAR_WIDTH, VAR_LANE_ID, VAR_LANEPOSITION];
/// At most this many vehicles' routes are asked for in one step's message.
const ROUTE_GETS_PER_STEP: usize = 8;
const SIM_VARS: &[u8] = &[VAR_TIME, VAR_DEPARTED_VEHICLES_IDS, VAR_ARRIVED_VEHICLES_IDS, VAR_COLLIDING_VEHICLES_IDS];

/// Options of the environment that are not part of the scene.
#[derive(Debug, Clone)]
pub struct EnvOptions {
    /// Subscribe to every vehicle of the scene (for traces); off = only the sensing radius.
    pub record_poses: bool,
    /// Override the scene's step cap (in 0.1 s simulation steps, whatever `action_repeat`).
    pub max_steps: Option<u32>,
    /// Simulation steps of 0.1 s each action is held for (the spec's `action_repeat`): one
    /// environment step is this many of SUMO's, its reward and cost their sums. 1 = the paper.
    pub action_repeat: u32,
    /// Where SUMO's stderr file goes.
    pub log_dir: std::path::PathBuf,
}

impl Default for EnvOptions {
    fn default() -> Self {
        EnvOptions {
            record_poses: true,
            max_steps: None,
            action_repeat: 1,
            log_dir: std::env::temp_dir().join("brainsad-sumo"),
        }
    }
}

/// The ego's subscribed variables after a step.
#[derive(Debug, Clone, Default)]
struct EgoVars {
    state: VehicleState,
    accel: f64,
    lane: String,
    lat_pos: f64,
    allowed_speed: f64,
    odometer: f64,
    lane_pos: f64,
}

impl EgoVars {
    fn from_result(v: &VariableResult) -> Result<Self> {
        Ok(EgoVars {
            state: VehicleState::from_result(v)?,
            accel: v.f64(VAR_ACCELERATION).unwrap_or(0.0),
            lane: v.string(VAR_LANE_ID).unwrap_or_default().to_string(),
            lat_pos: v.f64(VAR_LATERAL_LANE_POSITION).unwrap_or(0.0),
            allowed_speed: v.f64(VAR_ALLOWED_SPEED).unwrap_or(13.89),
            odometer: v.f64(VAR_DISTANCE).unwrap_or(0.0),
            lane_pos: v.f64(VAR_LANEPOSITION).unwrap_or(0.0),
        })
    }
}

pub struct SumoEnv {
    client: Client,
    scene: PreparedScene,
    net: Network,
    opts: EnvOptions,
    ego_id: String,
    batch: Batch,
    ego: EgoVars,
    last_obs: Option<Observation>,
    /// Metres from the ego's departure to the end of its route.
    route_length: f64,
    /// The ego's route (edge ids), for its predicted path.
    ego_route: Vec<String>,
    start_odometer: f64,
    steps: u32,
    time: f64,
    /// Every vehicle the ego's context subscription returned (the ego included): the whole
    /// scene when poses are recorded, else those within the sensing radius.
    nearby: Vec<(String, Pose)>,
    /// Lane id and lane position of each of `nearby`, in the same order.
    nearby_lanes: Vec<(String, f64)>,
    /// Routes (edge ids) of the vehicles seen within the sensing radius, asked for once.
    routes: HashMap<String, Vec<String>>,
    /// Predicted TTC of every vehicle within the sensing radius at the last step or reset.
    ttcs: Vec<(String, f64)>,
    /// The scene's sudden vehicles released by the ego's approach.
    releases: Releases,
    done: bool,
    /// Consecutive steps the steer has pushed past the road's edge.
    edge_push: u32,
}

impl SumoEnv {
    /// Starts SUMO for `scene`. The first `reset` loads the first episode.
    pub fn new(sumo: &Sumo, scene: PreparedScene, opts: EnvOptions) -> Result<Self> {
        let net = Network::load(&scene.net_file)?;
        // SUMO_HOME lets SUMO validate the scenario's XML against its schemas (without it SUMO
        // disables validation and warns on every start).
        let envs: Vec<(String, String)> =
            sumo.home.iter().map(|h| ("SUMO_HOME".to_string(), h.display().to_string())).collect();
        let client = Client::launch_with_env(&sumo.sumo, &scene.sumo_args(0), &opts.log_dir, &envs)?;
        Ok(SumoEnv {
            client,
            ego_id: scene.ego.id().to_string(),
            scene,
            net,
            opts,
            batch: Batch::new(),
            ego: EgoVars::default(),
            last_obs: None,
            route_length: 1.0,
            ego_route: Vec::new(),
            start_odometer: 0.0,
            steps: 0,
            time: 0.0,
            nearby: Vec::new(),
            nearby_lanes: Vec::new(),
            routes: HashMap::new(),
            ttcs: Vec::new(),
            done: true,
            edge_push: 0,
            releases: Releases::default(),
        })
    }

    /// Plans the scene's released sudden vehicles against the ego's route (from where it
    /// departed), for the episode that starts.
    fn plan_releases(&mut self) -> Result<()> {
        if self.scene.releases.is_empty() {
            return Ok(());
        }
        let net = &self.net;
        let ahead = net.route_ahead(&self.ego.lane, &self.ego_route);
        let ego_path = net.path_ahead(&self.ego.lane, self.ego.lane_pos, ahead, self.route_length + 10.0);
        self.releases = Releases::plan(
            &self.scene.releases,
            |r| {
                let lane = net.lane(&r.lane)?;
                Some((lane.length, net.path_ahead(&r.lane, 0.0, Some(&r.edges[1..]), lane.length + 100.0)))
            },
            &ego_path,
        )
        .map_err(|m| Error::scene(&self.scene.net_file, m))?;
        Ok(())
    }

    pub fn scene(&self) -> &PreparedScene {
        &self.scene
    }
    pub fn network(&self) -> &Network {
        &self.net
    }
    /// The TraCI client (for tests and benchmarks that need raw access).
    pub fn client_mut(&mut self) -> &mut Client {
        &mut self.client
    }
    pub fn sumo_version(&self) -> &str {
        &self.client.software
    }
    pub fn net_file(&self) -> &Path {
        &self.scene.net_file
    }

    fn sim_strings(subs: &[SubscriptionResult], var: u8) -> &[String] {
        for s in subs {
            if let SubscriptionResult::Variable(v) = s {
                if v.response == SIMULATION_VARIABLES {
                    return v.get(var).and_then(|x| x.as_string_list()).unwrap_or(&[]);
                }
            }
        }
        &[]
    }

    /// Steps until the ego has departed, giving up once the simulation passes `deadline` (s)
    /// with the ids of the vehicles that do exist then, nearest to the ego's id first.
    fn wait_for_ego(&mut self, deadline: f64) -> Result<()> {
        loop {
            let subs = self.client.step(0.0)?;
            if Self::sim_strings(&subs, VAR_DEPARTED_VEHICLES_IDS).iter().any(|v| v == &self.ego_id) {
                return Ok(());
            }
            let time = subs
                .iter()
                .find_map(|s| match s {
                    SubscriptionResult::Variable(v) if v.response == SIMULATION_VARIABLES => v.f64(VAR_TIME),
                    _ => None,
                })
                .unwrap_or(f64::INFINITY);
            if time > deadline {
                let mut ids: Vec<String> =
                    self.client.get(DOM_VEHICLE, TRACI_ID_LIST, "")?.as_string_list().unwrap_or(&[]).to_vec();
                ids.sort_by_key(|v| (crate::env::network::edit_distance(v, &self.ego_id), v.clone()));
                let shown = if ids.is_empty() {
                    "none".to_string()
                } else {
                    ids.iter().take(10).cloned().collect::<Vec<_>>().join(", ")
                };
                return Err(Error::Env(format!(
                    "the ego '{}' had not departed by {time:.1} s in scene '{}' (SUMO drops a vehicle it cannot insert within --max-depart-delay 1 s, and one that is not in the scenario never departs); vehicles in the simulation then ({}, nearest ids first): {shown}",
                    self.ego_id,
                    self.scene.name,
                    ids.len()
                )));
            }
        }
    }

    fn absorb(&mut self, result: &SubscriptionResult) -> Result<()> {
        match result {
            SubscriptionResult::Variable(v) if v.response == VEHICLE_VARIABLES && v.object == self.ego_id => {
                self.ego = EgoVars::from_result(v)?;
            }
            SubscriptionResult::Variable(v) if v.response == SIMULATION_VARIABLES => {
                if let Some(t) = v.f64(VAR_TIME) {
                    self.time = t;
                }
            }
            SubscriptionResult::Context(c) if c.response == VEHICLE_CONTEXT => {
                Self::poses_of(c, &mut self.nearby, &mut self.nearby_lanes)?
            }
            _ => {}
        }
        Ok(())
    }

    fn poses_of(c: &ContextResult, out: &mut Vec<(String, Pose)>, lanes: &mut Vec<(String, f64)>) -> Result<()> {
        out.clear();
        lanes.clear();
        for v in &c.objects {
            let s = VehicleState::from_result(v)?;
            out.push((s.id.clone(), Pose::from_sumo(&s)));
            lanes.push((v.string(VAR_LANE_ID).unwrap_or_default().to_string(), v.f64(VAR_LANEPOSITION).unwrap_or(0.0)));
        }
        Ok(())
    }

    /// A vehicle's predicted motion: along its lanes ahead (by its route when known, else as far
    /// as the network fixes them), far enough for the TTC horizon.
    fn track(&self, pose: &Pose, lane: &str, lane_pos: f64, route: Option<&[String]>) -> Track {
        let ahead_route = route.and_then(|r| self.net.route_ahead(lane, r));
        let length = pose.speed.abs() * TTC_HORIZON + pose.length + 5.0;
        Track::along(pose, &self.net.path_ahead(lane, lane_pos, ahead_route, length))
    }

    /// The predicted TTC of every vehicle within the sensing radius (by box gap), into `ttcs`.
    fn predict_ttcs(&mut self) {
        let ego_pose = Pose::from_sumo(&self.ego.state);
        let predictor =
            TtcPredictor::new(self.track(&ego_pose, &self.ego.lane, self.ego.lane_pos, Some(&self.ego_route)));
        let radius = self.scene.sensing_radius;
        let mut ttcs = std::mem::take(&mut self.ttcs);
        ttcs.clear();
        for ((id, p), (lane, pos)) in self.nearby.iter().zip(&self.nearby_lanes) {
            if id == &self.ego_id || !within_radius(&ego_pose, p, radius) {
                continue;
            }
            let route = self.routes.get(id).map(Vec::as_slice);
            ttcs.push((id.clone(), predictor.ttc(&self.track(p, lane, *pos, route))));
        }
        self.ttcs = ttcs;
    }

    /// The predicted TTC of every vehicle within the sensing radius at the last step (or
    /// reset), by id.
    pub fn vehicle_ttcs(&self) -> &[(String, f64)] {
        &self.ttcs
    }

    /// One context subscription serves both the observation and the scene's poses: its range
    /// covers the whole network when poses are recorded (filtered to the sensing radius for
    /// the observation), else the sensing radius plus a margin (SUMO measures from the
    /// front bumper, we from box to box), so both modes observe exactly the same vehicles.
    fn context_range(&self) -> f64 {
        if self.opts.record_poses {
            self.scene.sensing_radius.max(self.net.diameter() + 10.0)
        } else {
            self.scene.sensing_radius + 15.0
        }
    }

    /// Lateral offset of the ego's centre from its road's centre line (positive = left), and
    /// the road's half width.
    fn lateral_offset(&self) -> (f64, f64) {
        let Some(edge) = self.net.edge_of_lane(&self.ego.lane) else { return (0.0, f64::INFINITY) };
        let index: usize = self.ego.lane.rsplit('_').next().and_then(|i| i.parse().ok()).unwrap_or(0);
        let below: f64 = edge.lanes.iter().take(index).map(|l| l.width).sum();
        let lane_w = edge.lanes.get(index).map(|l| l.width).unwrap_or(3.2);
        let half = 0.5 * edge.width();
        (below + 0.5 * lane_w + self.ego.lat_pos - half, half)
    }

    fn observe(&self) -> Observation {
        let ego = Pose::from_sumo(&self.ego.state);
        let others = self.nearby.iter().filter(|(id, _)| id != &self.ego_id).map(|(id, p)| (id.as_str(), p));
        let ttc_of =
            |id: &str, _: &Pose| self.ttcs.iter().find(|(v, _)| v == id).map(|(_, t)| *t).unwrap_or(f64::INFINITY);
        let neighbours = sectors(&ego, others, self.scene.sensing_radius, ttc_of);
        let in_junction = self.ego.lane.starts_with(':');
        let lane_length = self
            .net
            .edge_of_lane(&self.ego.lane)
            .and_then(|e| e.lanes.iter().find(|l| l.id == self.ego.lane))
            .map(|l| l.length)
            .unwrap_or(f64::INFINITY);
        // The lateral position: the centre's offset over the body's room to the road's edge.
        let (offset, half) = self.lateral_offset();
        let room = (half - 0.5 * self.ego.state.width).max(0.1);
        let lateral = if room.is_finite() { offset / room } else { 0.0 };
        let to_junction = if in_junction { 0.0 } else { (lane_length - self.ego.lane_pos).max(0.0) };
        let road = RoadPosition { lateral, speed_limit: self.ego.allowed_speed, to_junction };
        Observation {
            state: state_vector(&neighbours, &ego, self.scene.sensing_radius, road),
            neighbours,
            ego_speed: self.ego.state.speed,
            speed_limit: self.ego.allowed_speed,
            to_junction,
            in_junction,
        }
    }
}

impl Environment for SumoEnv {
    fn reset(&mut self, seed: u64) -> Result<Observation> {
        self.client.load(&self.scene.sumo_args(seed))?;
        self.batch.clear();
        self.batch.subscribe(DOM_SIMULATION, "", 0.0, 1e9, SIM_VARS);
        self.client.execute_ok(&self.batch)?;
        self.batch.clear();
        let (depart, depart_by) = match &self.scene.ego {
            EgoSource::InRoutes { depart, depart_by, .. } => (*depart, *depart_by),
            EgoSource::Insert { depart, .. } => (Some(*depart), None),
        };
        if let Some(d) = depart.filter(|d| *d > DT) {
            self.batch.step(d - DT);
            self.client.execute_ok(&self.batch)?;
        }
        if let EgoSource::Insert { id, route, depart_speed, .. } = &self.scene.ego {
            self.batch.clear();
            self.batch.route_add("brainsad_ego_route", route).vehicle_add(
                id,
                "brainsad_ego_route",
                "DEFAULT_VEHTYPE",
                "now",
                &depart_speed.to_string(),
            );
            self.client.execute_ok(&self.batch)?;
        }
        self.wait_for_ego(depart_by.or(depart).map_or(UNKNOWN_DEPART_DEADLINE, |d| d + EGO_DEPART_GRACE))?;

        // The ego's own limits, from SUMO (its vType, SUMO's defaults filled in), and its route.
        self.batch.clear();
        let ego = self.ego_id.clone();
        for var in [VAR_ACCEL, VAR_DECEL, VAR_MAXSPEED, VAR_MAXSPEED_LAT, VAR_EDGES] {
            self.batch.get(DOM_VEHICLE, var, &ego);
        }
        let batch = std::mem::take(&mut self.batch);
        let replies = self.client.execute_ok(&batch);
        self.batch = batch;
        let values: Vec<Option<traci::Value>> =
            replies?.into_iter().map(|r| if let Response::Value(v) = r { Some(v) } else { None }).collect();
        let number =
            |i: usize| values.get(i).and_then(|v| v.as_ref()).and_then(traci::Value::as_f64).filter(|x| *x > 0.0);
        if let (Some(a), Some(d), Some(v), Some(l)) = (number(0), number(1), number(2), number(3)) {
            (self.scene.ego_accel, self.scene.ego_decel, self.scene.ego_max_speed, self.scene.ego_lat_speed) =
                (a, d, v, l);
        }
        let edges = values.get(4).and_then(|v| v.as_ref()).and_then(|v| v.as_string_list()).unwrap_or(&[]).to_vec();
        self.route_length = self.net.route_length(&edges).map_err(|m| Error::scene(&self.scene.net_file, m))?;
        self.ego_route = edges;

        self.batch.clear();
        let range = self.context_range();
        // SUMO's sublane model realises a changeSublane over several steps, limited by the
        // vType's lateral speed and acceleration (a 0.15 m command moved 0.01-0.05 m a step).
        // The ego's own limits are raised above the largest command so that every step's
        // command is realised within that step; the action keeps its documented scale.
        let lat_cap = LAT_LIMIT_FACTOR * self.scene.ego_lat_speed;
        let lat_accel = 2.0 * lat_cap / DT;
        self.batch
            .vehicle_set_speed_mode(&ego, EGO_SPEED_MODE)
            // The ego's limit is the road's: SUMO's per-vehicle speed factor (default
            // normc(1, 0.1)) made it 11-16 m/s on a 13.89 m/s road, a different limit each
            // episode for the reward's overspeed term and SLC.
            .vehicle_set_speed_factor(&ego, 1.0)
            .vehicle_set_lane_change_mode(&ego, 0)
            .vehicle_set_max_speed_lat(&ego, lat_cap)
            .vehicle_set_parameter(&ego, "laneChangeModel.lcMaxSpeedLatStanding", &lat_cap.to_string())
            .vehicle_set_parameter(&ego, "laneChangeModel.lcAccelLat", &lat_accel.to_string())
            .vehicle_set_parameter(&ego, "laneChangeModel.lcSigma", "0")
            .vehicle_set_color(&ego, [255, 0, 0, 255])
            .subscribe(DOM_VEHICLE, &ego, 0.0, 1e9, EGO_VARS)
            .subscribe_context(DOM_VEHICLE, &ego, 0.0, 1e9, DOM_VEHICLE, range, CONTEXT_VARS);
        let batch = std::mem::take(&mut self.batch);
        let replies = self.client.execute_ok(&batch);
        self.batch = batch;
        for r in replies? {
            if let Response::Subscribed(s) = r {
                self.absorb(&s)?;
            }
        }
        self.start_odometer = self.ego.odometer;
        self.routes.clear();
        self.routes.insert(self.ego_id.clone(), self.ego_route.clone());
        self.predict_ttcs();
        // The odometer starts where the ego departs (its front at its depart position), so the
        // distance to drive is the route's length less that position.
        self.route_length = (self.route_length - self.ego.lane_pos).max(1.0);
        self.steps = 0;
        self.edge_push = 0;
        self.plan_releases()?;
        self.done = false;
        let obs = self.observe();
        self.last_obs = Some(obs.clone());
        Ok(obs)
    }

    /// `action` held for `action_repeat` simulation steps (fewer when the episode ends within
    /// them): the last one's observation and record, the sums of their reward, cost and
    /// progress, the lowest TTC, every refused command.
    fn step(&mut self, action: Action) -> Result<Transition> {
        if self.done {
            return Err(Error::Env("step after the episode ended: call reset first".into()));
        }
        let mut t = self.sim_step(action)?;
        for _ in 1..self.opts.action_repeat.max(1) {
            if t.ending.is_some() {
                break;
            }
            let next = self.sim_step(action)?;
            let mut refused = std::mem::take(&mut t.info.refused);
            refused.extend(next.info.refused.iter().cloned());
            let min_ttc = t.info.min_ttc.min(next.info.min_ttc);
            let progress = t.info.progress + next.info.progress;
            t = Transition { reward: t.reward + next.reward, cost: t.cost + next.cost, ..next };
            t.info.refused = refused;
            t.info.min_ttc = min_ttc;
            t.info.progress = progress;
        }
        Ok(t)
    }

    fn step_length(&self) -> f64 {
        DT * self.opts.action_repeat.max(1) as f64
    }

    fn max_brake(&self) -> f64 {
        self.scene.ego_decel
    }
    fn max_accel(&self) -> f64 {
        self.scene.ego_accel
    }
    fn max_steps(&self) -> u32 {
        self.max_sim_steps().div_ceil(self.opts.action_repeat.max(1))
    }
}

impl SumoEnv {
    /// The step cap in simulation steps.
    fn max_sim_steps(&self) -> u32 {
        self.opts.max_steps.unwrap_or(self.scene.max_steps)
    }

    /// One 0.1 s simulation step under `action`.
    fn sim_step(&mut self, action: Action) -> Result<Transition> {
        let steer = action[0].clamp(-1.0, 1.0) as f64;
        let accel_cmd = action[1].clamp(-1.0, 1.0) as f64;
        let accel = if accel_cmd >= 0.0 { accel_cmd * self.scene.ego_accel } else { accel_cmd * self.scene.ego_decel };
        let speed = (self.ego.state.speed + accel * DT).clamp(0.0, self.scene.ego_max_speed);
        // Steer > 0 = right; SUMO's lateral distance > 0 = left.
        let lat_dist = -steer * self.scene.ego_lat_speed * DT;
        let (offset, half_width) = self.lateral_offset();
        let past_edge = (offset + lat_dist).abs() + 0.5 * self.ego.state.width > half_width + OFF_ROAD_MARGIN;
        self.edge_push = if past_edge { self.edge_push + 1 } else { 0 };
        let off_road = self.edge_push >= OFF_ROAD_PUSH_STEPS;
        let prev_odometer = self.ego.odometer;

        self.batch.clear();
        let ego = self.ego_id.clone();
        self.batch.vehicle_set_speed(&ego, speed);
        // Sudden vehicles the ego's approach releases, on the road after this step (their
        // position from the ego's state before it).
        for due in self.releases.due(self.ego.state.x, self.ego.state.y, self.ego.state.speed) {
            let r = due.release;
            self.batch
                .vehicle_add_at(
                    &r.id,
                    &r.route,
                    &r.vtype,
                    "now",
                    &format!("{:.2}", due.depart_pos),
                    &r.speed.to_string(),
                )
                .vehicle_set_speed(&r.id, r.speed)
                // Safe speed only (leaders): it holds its speed through the turn instead of
                // slowing to the internal lane's limit (9 m/s fell to 6.3 at scene B's left turn).
                .vehicle_set_speed_mode(&r.id, RELEASED_SPEED_MODE);
        }
        if lat_dist.abs() > 1e-4 && !past_edge {
            self.batch.vehicle_change_sublane(&ego, lat_dist);
        }
        // The routes of vehicles newly within the sensing radius, asked for in this message
        // (answered from the state before the step; a route does not change with it).
        let first_get = self.batch.len();
        let mut asked = Vec::new();
        for (id, _) in &self.ttcs {
            if asked.len() < ROUTE_GETS_PER_STEP && !self.routes.contains_key(id) {
                self.batch.get(DOM_VEHICLE, VAR_EDGES, id);
                asked.push(id.clone());
            }
        }
        self.batch.step(0.0);
        let batch = std::mem::take(&mut self.batch);
        let replies = self.client.execute(&batch);
        self.batch = batch;
        let mut refused = Vec::new();
        let mut subs = Vec::new();
        for (i, r) in replies?.into_iter().enumerate() {
            let route_of = i.checked_sub(first_get).and_then(|k| asked.get(k));
            match (r, route_of) {
                (Response::Value(v), Some(id)) => {
                    self.routes.insert(id.clone(), v.as_string_list().unwrap_or(&[]).to_vec());
                }
                (Response::Failed { .. }, Some(id)) => {
                    self.routes.insert(id.clone(), Vec::new());
                }
                (Response::Failed { command, message, .. }, None) => refused.push(format!("{command}: {message}")),
                (Response::Step(s), _) => subs = s,
                _ => {}
            }
        }
        self.steps += 1;
        let arrived = Self::sim_strings(&subs, VAR_ARRIVED_VEHICLES_IDS).iter().any(|v| v == &ego);
        let sumo_collision = Self::sim_strings(&subs, VAR_COLLIDING_VEHICLES_IDS).iter().any(|v| v == &ego);
        let ego_seen = subs.iter().any(
            |s| matches!(s, SubscriptionResult::Variable(v) if v.response == VEHICLE_VARIABLES && v.object == ego),
        );
        if !ego_seen {
            self.nearby.clear();
        }
        for s in &subs {
            self.absorb(s)?;
        }
        if !ego_seen && !arrived && !sumo_collision {
            return Err(Error::Env(format!(
                "the ego '{ego}' left the simulation without arriving at step {}",
                self.steps
            )));
        }

        let ego_pose = Pose::from_sumo(&self.ego.state);
        let geometric_collision = ego_seen
            && self.nearby.iter().any(|(id, p)| {
                id != &ego
                    && (p.x - ego_pose.x).hypot(p.y - ego_pose.y) < p.length + ego_pose.length
                    && boxes_overlap(&ego_pose, p)
            });
        let collision = sumo_collision || geometric_collision;
        let ending = if collision {
            Some(Ending::Collision)
        } else if off_road {
            Some(Ending::OffRoad)
        } else if arrived {
            Some(Ending::Success)
        } else if self.steps >= self.max_sim_steps() {
            Some(Ending::Timeout)
        } else {
            None
        };
        let done_before = prev_odometer - self.start_odometer;
        // Progress is capped at what remains of the route, so a whole route earns exactly its
        // 80 however the ego drove it; the arrival step adds whatever remains.
        let remaining = (self.route_length - done_before).max(0.0);
        let progress = if arrived { remaining } else { (self.ego.odometer - prev_odometer).clamp(0.0, remaining) };
        if ego_seen {
            self.predict_ttcs();
        } else {
            self.ttcs.clear();
        }
        let obs = if ego_seen { self.observe() } else { self.last_obs.clone().expect("reset first") };
        // Over every vehicle within the sensing radius (by box gap), not only the six sector
        // neighbours.
        let min_ttc = self.ttcs.iter().map(|(_, t)| *t).fold(f64::INFINITY, f64::min);
        let crashed = ending.is_some_and(|e| e.is_crash());
        let reward = reward::reward(
            progress,
            self.route_length,
            self.ego.state.speed,
            self.ego.allowed_speed,
            self.edge_push > 0,
            ending,
        );
        let cost = reward::cost(min_ttc, crashed);
        let info = StepInfo {
            time: self.time,
            ego: ego_pose,
            ego_accel: self.ego.accel,
            speed_limit: self.ego.allowed_speed,
            lateral_offset: self.lateral_offset().0,
            neighbours: obs.neighbours.clone(),
            min_ttc,
            collision,
            progress,
            route_done: (done_before + progress).min(self.route_length),
            route_length: self.route_length,
            refused,
            poses: if self.opts.record_poses { self.nearby.clone() } else { Vec::new() },
        };
        self.done = ending.is_some();
        self.last_obs = Some(obs.clone());
        Ok(Transition { obs, reward, cost, ending, info })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn response_ids_are_traci_s() {
        // Subscribing adds 0x30 to a domain's get command (0x20 less for a context), a response
        // 0x10: simulation 0xab + 0x40 = 0xeb, vehicle 0xa4 + 0x40 = 0xe4, context 0xa4 - 0x10 = 0x94.
        assert_eq!((SIMULATION_VARIABLES, VEHICLE_VARIABLES, VEHICLE_CONTEXT), (0xeb, 0xe4, 0x94));
    }
}
