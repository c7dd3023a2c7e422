//! brainsad: the Brain-SAD safe-driving RL agent on SUMO, its baselines, experiments and
//! reports. The TraCI protocol lives in the `traci` workspace crate.
//!
//! # Map
//! - [`scene`]: declarative scenes (YAML) and their compilation to SUMO files ([`scene::prepare`]).
//! - [`env`]: the [`env::Environment`] trait and its SUMO implementation ([`env::sumo_env`]): the
//!   observation of eq (1), reward and cost, the road network and geometry, finding or installing
//!   SUMO ([`env::sumo`]), and the scripted drivers ([`env::scripted`]).
//! - [`agent`]: Brain-SAD as four parts (world model, long-term policy, short-term policy, gate),
//!   each built from its config section (`agent::config::{WorldModelConfig, ..}`), its online
//!   step, offline update (eq 16-20), checkpoints and training rounds.
//! - [`episode`]: the [`episode::Policy`] trait every driver implements and the one episode loop
//!   ([`episode::run_episodes`]) with its [`episode::Observer`] seam.
//! - [`experiment`]: specs, plans and sweeps (local or Slurm), one run's directory, its tables,
//!   metrics, Rerun recording and provenance; a finished run read back once
//!   (`experiment::finished::FinishedRun`) for the report and `bench learning`.
//! - [`report`]: the paper's Tables 1-5 and the training curves from a spec's finished runs.
//! - `bench`: `brainsad bench env | agent | learning | train`, and a step's FLOP count.
//! - [`cli`]: the command line: clap's raw flags resolved into the library's option structs
//!   (the only module that knows clap), and the only place that sets process-wide state.
//! - [`profile`] (time per phase), [`rng`] (the seeded generator), [`error`].
//!
//! The public surface is what `main.rs` and the integration tests use; the modules only the
//! crate uses (`bench`, the agent's parts, ...) are `pub(crate)`
//! (docs/architecture.md, "The library's public surface").
//!
//! # Data flow
//! ```text
//! spec (YAML) --experiment::spec--> plan of runs --experiment::sweep / run-->
//!   scene --scene::prepare--> SUMO files --env::sumo_env--> Environment
//!   Environment <--episode::run_episodes--> Policy (agent::Agent, env::scripted, baselines)
//!        | observers
//!        v
//!   experiment::tables (Parquet) -> experiment::metrics (metrics.json) -> report (Tables 1-5)
//!   experiment::trace (Rerun .rrd)  -> cli::view
//! ```

pub mod agent;
pub mod baselines;
pub(crate) mod bench;
pub mod cli;
pub mod env;
pub mod episode;
pub mod error;
pub mod experiment;
pub mod profile;
pub mod report;
pub mod rng;
pub mod scene;

pub use error::{Error, Result};
