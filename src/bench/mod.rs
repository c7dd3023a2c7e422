//! The benchmarks behind `brainsad bench`: the environment's step rate against SUMO alone and
//! the Python TraCI client ([`env`]), the agent's online step and offline update against a
//! plain matmul ([`agent`]), whether Brain-SAD learns ([`learning`]), and one real training run
//! broken down by phase ([`train`], from the runs' `crate::profile`), with the step's compute
//! floor counted from the networks' shapes ([`flops`]).

pub mod agent;
pub mod env;
pub mod flops;
pub mod learning;
pub mod train;
