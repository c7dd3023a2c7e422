//! brainsad's own TraCI client for SUMO (API version 22, SUMO 1.28).
//!
//! It owns the byte protocol ([`wire`]), batches of commands that travel as one message
//! ([`batch`]), subscription results decoded into plain structs ([`subscription`]), the
//! connection ([`client`]) and the SUMO child process ([`process`]).
//!
//! # Why our own client and not traci-rs
//! traci-rs 0.2 (crates.io) sends one command per round trip, as the official Python client
//! does. An RL step needs a speed set, a lateral move and a step with every subscription
//! result: here that is one [`Batch`] and one round trip, which is what makes our environment
//! step within a small factor of SUMO stepping alone. We also want our own typed errors (SUMO's
//! refusal text, a lost connection with the tail of SUMO's stderr, read timeouts instead of
//! hangs), SUMO's quirks mended in one place (the collisions value's wrong item count), and
//! byte-exact tests of our own.

pub mod batch;
pub mod client;
pub mod error;
pub mod ids;
pub mod process;
pub mod subscription;
pub mod wire;

pub use batch::{Batch, Response};
pub use client::Client;
pub use error::TraciError;
pub use process::SumoProcess;
pub use subscription::{ContextResult, SubscriptionResult, VariableResult, VehicleState, VEHICLE_STATE_VARS};
pub use wire::Value;
