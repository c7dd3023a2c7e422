//! brainsad: the Brain-SAD safe-driving RL agent on SUMO.
//!
//! This crate owns the SUMO side of the project: finding or installing SUMO ([`sumo`]), scene
//! definitions ([`scene`]) and their compilation ([`prepare`]), the road network ([`network`]),
//! the observation of eq (1) ([`observation`]), reward and cost ([`reward`]), the environment
//! ([`env`], [`sumo_env`]), scripted policies and rollouts ([`scripted`], [`episode`]), the
//! environment benchmark ([`bench_env`]) and the command line ([`cli`]). The TraCI protocol lives
//! in the `traci` workspace crate.

pub mod agent;
pub mod bench_agent;
pub mod bench_env;
pub mod bench_learning;
pub mod bench_train;
pub mod claim;
pub mod cli;
pub mod curves;
pub mod env;
pub mod episode;
pub mod error;
pub mod geometry;
pub mod metrics;
pub mod network;
pub mod observation;
pub mod profile;
pub mod prepare;
pub mod provenance;
pub mod report;
pub mod reward;
pub mod rng;
pub mod run_one;
pub mod run;
pub mod scene;
pub mod scripted;
pub mod slurm;
pub mod spec;
pub mod spec_check;
pub mod sumo;
pub mod sumo_env;
pub mod sweep;
pub mod tables;
pub mod trace;
pub mod train;
pub mod view;

pub use error::{Error, Result};
