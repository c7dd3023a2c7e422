//! brainsad's one integration-test binary. Every test here drives a real SUMO process (found
//! or installed by `brainsad::env::sumo::locate`) or the real `brainsad` binary.

mod agent;
mod baseline_runs;
mod baselines;
mod cli;
mod common;
mod custom;
mod metrics;
mod scenes;
mod slurm;
mod spec_errors;
mod sweep;
mod sweep_claims;
mod toy;
mod trace;
mod traci_live;
