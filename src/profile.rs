//! Where a run's time goes: wall-clock time per named phase of the training loop (the agent's
//! parts, the environment, each observer), accumulated with `Instant` around each phase (a few
//! tens of nanoseconds a measurement). Every run writes its profile to `profile.json`;
//! `brainsad bench train` prints it as a per-step breakdown against the whole-process wall time.

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

/// The phases, in the order the loop runs them (docs/performance.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// `env.reset` at an episode's start (SUMO's load and the departure).
    Reset,
    /// Step 1: N_c candidates from the old long-term policy.
    Candidates,
    /// Step 2, eq (2)-(3): the L-step imagination of every candidate.
    Imagination,
    /// Eq (4): the gate.
    Gate,
    /// Eq (5)-(10): critics, Psi, the duals and the weights (buffer states' candidates and their
    /// imagination included).
    EStep,
    /// Eq (11): the M-step's gradient step.
    MStep,
    /// The executed long-term action sampled from the updated policy.
    LongAction,
    /// Eq (12)-(15): the short-term policy's action and projection.
    ShortTerm,
    /// The environment step (TraCI round trips and SUMO's simulation step).
    Environment,
    /// Storing the transition in the replay buffer (and ending its episode).
    Buffer,
    /// Eq (16)-(20): the offline update, every `offline_every` steps.
    Offline,
    /// Parts of the offline update (each also inside [`Phase::Offline`]): sampling its batches,
    OfflineBatches,
    /// eq (16)'s model loss,
    OfflineModel,
    /// eq (17)'s gate loss (the signals replayed up to the window included),
    OfflineGate,
    /// eq (18)'s reward and cost critic losses (their TD targets included),
    OfflineLong,
    /// eq (19)'s short-term critic and actor losses,
    OfflineShort,
    /// eq (20)'s sum and both backward passes,
    OfflineBackward,
    /// the optimiser steps and the targets' Polyak averaging.
    OfflineSteps,
    /// Observers: the step and episode tables.
    Tables,
    /// Observers: the Rerun recording.
    Trace,
    /// Observers: the log and the progress display.
    Progress,
}

impl Phase {
    pub const ALL: [Phase; 21] = [
        Phase::Reset,
        Phase::Candidates,
        Phase::Imagination,
        Phase::Gate,
        Phase::EStep,
        Phase::MStep,
        Phase::LongAction,
        Phase::ShortTerm,
        Phase::Environment,
        Phase::Buffer,
        Phase::Offline,
        Phase::OfflineBatches,
        Phase::OfflineModel,
        Phase::OfflineGate,
        Phase::OfflineLong,
        Phase::OfflineShort,
        Phase::OfflineBackward,
        Phase::OfflineSteps,
        Phase::Tables,
        Phase::Trace,
        Phase::Progress,
    ];

    pub fn name(&self) -> &'static str {
        match self {
            Phase::Reset => "environment reset",
            Phase::Candidates => "candidates",
            Phase::Imagination => "imagination (eq 2-3)",
            Phase::Gate => "gate (eq 4)",
            Phase::EStep => "E-step (eq 5-10)",
            Phase::MStep => "M-step (eq 11)",
            Phase::LongAction => "long-term action",
            Phase::ShortTerm => "short-term step (eq 12-15)",
            Phase::Environment => "environment step",
            Phase::Buffer => "buffer",
            Phase::Offline => "offline update (eq 16-20)",
            Phase::OfflineBatches => "- of which: batches",
            Phase::OfflineModel => "- of which: model loss (eq 16)",
            Phase::OfflineGate => "- of which: gate loss (eq 17)",
            Phase::OfflineLong => "- of which: long-term critics (eq 18)",
            Phase::OfflineShort => "- of which: short-term losses (eq 19)",
            Phase::OfflineBackward => "- of which: backward (eq 20)",
            Phase::OfflineSteps => "- of which: optimisers, Polyak",
            Phase::Tables => "observer: tables",
            Phase::Trace => "observer: trace",
            Phase::Progress => "observer: log, progress",
        }
    }

    /// The phase this one is a part of (its time is inside that phase's too).
    pub fn part_of(&self) -> Option<Phase> {
        match self {
            Phase::OfflineBatches
            | Phase::OfflineModel
            | Phase::OfflineGate
            | Phase::OfflineLong
            | Phase::OfflineShort
            | Phase::OfflineBackward
            | Phase::OfflineSteps => Some(Phase::Offline),
            _ => None,
        }
    }

    /// Part of the agent's compute (against the environment and the writers); the parts of a
    /// phase are counted in it, not again.
    pub fn is_agent(&self) -> bool {
        matches!(
            self,
            Phase::Candidates
                | Phase::Imagination
                | Phase::Gate
                | Phase::EStep
                | Phase::MStep
                | Phase::LongAction
                | Phase::ShortTerm
                | Phase::Buffer
                | Phase::Offline
        )
    }
}

/// Accumulated time and count per phase.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Profile {
    /// Seconds per phase, indexed like [`Phase::ALL`].
    pub seconds: Vec<f64>,
    pub counts: Vec<u64>,
}

impl Profile {
    pub fn new() -> Self {
        Profile { seconds: vec![0.0; Phase::ALL.len()], counts: vec![0; Phase::ALL.len()] }
    }

    fn index(p: Phase) -> usize {
        Phase::ALL.iter().position(|q| *q == p).expect("every phase is in ALL")
    }

    pub fn add(&mut self, p: Phase, d: Duration) {
        if self.seconds.len() != Phase::ALL.len() {
            *self = Profile::new();
        }
        let i = Self::index(p);
        self.seconds[i] += d.as_secs_f64();
        self.counts[i] += 1;
    }

    /// Adds the time since `start` to `p` and returns a new start (for phases back to back).
    pub fn lap(&mut self, p: Phase, start: Instant) -> Instant {
        let now = Instant::now();
        self.add(p, now - start);
        now
    }

    pub fn seconds(&self, p: Phase) -> f64 {
        self.seconds.get(Self::index(p)).copied().unwrap_or(0.0)
    }

    pub fn count(&self, p: Phase) -> u64 {
        self.counts.get(Self::index(p)).copied().unwrap_or(0)
    }

    /// The phases of both profiles summed.
    pub fn merge(&mut self, other: &Profile) {
        if self.seconds.len() != Phase::ALL.len() {
            *self = Profile::new();
        }
        for i in 0..Phase::ALL.len() {
            self.seconds[i] += other.seconds.get(i).copied().unwrap_or(0.0);
            self.counts[i] += other.counts.get(i).copied().unwrap_or(0);
        }
    }

    /// The time of the top-level phases (a part's time is already in its phase's).
    pub fn total(&self) -> f64 {
        Phase::ALL.iter().filter(|p| p.part_of().is_none()).map(|p| self.seconds(*p)).sum()
    }
}

/// A run's `profile.json`: the phases, the steps and episodes they covered, and the wall time
/// of the whole run (start-up, evaluation and the metrics included).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunProfile {
    pub steps: u64,
    pub episodes: u64,
    pub wall_seconds: f64,
    /// Wall time of the training episodes alone (from the first reset to the last episode's end).
    pub train_seconds: f64,
    pub profile: Profile,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_accumulate_and_merge() {
        let mut a = Profile::new();
        a.add(Phase::Environment, Duration::from_millis(3));
        a.add(Phase::Environment, Duration::from_millis(2));
        a.add(Phase::MStep, Duration::from_millis(1));
        assert!((a.seconds(Phase::Environment) - 0.005).abs() < 1e-12);
        assert_eq!(a.count(Phase::Environment), 2);
        let mut b = Profile::new();
        b.add(Phase::MStep, Duration::from_millis(4));
        b.merge(&a);
        // 4 + 1 ms of M-step in 2 calls; 5 ms of environment in 2 calls.
        assert!((b.seconds(Phase::MStep) - 0.005).abs() < 1e-12);
        assert_eq!((b.count(Phase::MStep), b.count(Phase::Environment)), (2, 2));
        assert!((b.total() - 0.010).abs() < 1e-12);
        assert!(Phase::Offline.is_agent() && !Phase::Trace.is_agent());
        // A part's time is inside its phase's: 2 ms of offline update, 1.5 ms of it backward,
        // adds 2 ms to the total, not 3.5.
        b.add(Phase::Offline, Duration::from_millis(2));
        b.add(Phase::OfflineBackward, Duration::from_micros(1500));
        assert!((b.total() - 0.012).abs() < 1e-12);
        assert_eq!(Phase::OfflineBackward.part_of(), Some(Phase::Offline));
        assert!(!Phase::OfflineBackward.is_agent());
    }
}
