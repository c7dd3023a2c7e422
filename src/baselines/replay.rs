//! The baselines' replay: a ring of transitions (s, a, r, c, s', done, violation) with uniform
//! sampling into flat batches, the running reward range (FNI-RL's SMBPO penalty reads it), and a
//! ring of imagined states (FNI-RL's virtual buffer).

use crate::env::observation::OBS_DIM;
use crate::rng::Rng;

#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub s: [f32; OBS_DIM],
    pub a: [f32; 2],
    pub r: f32,
    /// The environment's per-step cost in [0, 1].
    pub c: f32,
    pub s_next: [f32; OBS_DIM],
    /// s' is terminal (no bootstrap): collision, off-road or success; timeouts are not.
    pub done: bool,
    /// The step ended in a crash (collision or leaving the road): FNI-RL's violation.
    pub violation: bool,
}

/// A sampled batch, row-major.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    pub len: usize,
    pub s: Vec<f32>,
    pub a: Vec<f32>,
    pub r: Vec<f32>,
    pub c: Vec<f32>,
    pub s_next: Vec<f32>,
    pub done: Vec<f32>,
    pub violation: Vec<f32>,
}

pub struct Replay {
    rows: Vec<Step>,
    capacity: usize,
    written: usize,
    /// Smallest and largest reward stored so far.
    pub reward_range: Option<(f32, f32)>,
    /// The same over the steps that do not end the episode (`done` false: the terminal
    /// success and crash terms left out).
    pub running_reward_range: Option<(f32, f32)>,
}

impl Replay {
    pub fn new(capacity: usize) -> Self {
        Replay {
            rows: Vec::new(),
            capacity: capacity.max(1),
            written: 0,
            reward_range: None,
            running_reward_range: None,
        }
    }
    pub fn len(&self) -> usize {
        self.rows.len()
    }
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
    pub fn push(&mut self, step: Step) {
        let (lo, hi) = self.reward_range.unwrap_or((step.r, step.r));
        self.reward_range = Some((lo.min(step.r), hi.max(step.r)));
        if !step.done {
            let (lo, hi) = self.running_reward_range.unwrap_or((step.r, step.r));
            self.running_reward_range = Some((lo.min(step.r), hi.max(step.r)));
        }
        if self.rows.len() < self.capacity {
            self.rows.push(step);
        } else {
            self.rows[self.written % self.capacity] = step;
        }
        self.written += 1;
    }
    /// `n` rows drawn uniformly with replacement (empty when nothing is stored).
    pub fn sample(&self, n: usize, rng: &mut Rng) -> Batch {
        let mut b = Batch::default();
        if self.rows.is_empty() {
            return b;
        }
        for _ in 0..n {
            let row = &self.rows[rng.below(self.rows.len())];
            b.len += 1;
            b.s.extend_from_slice(&row.s);
            b.a.extend_from_slice(&row.a);
            b.r.push(row.r);
            b.c.push(row.c);
            b.s_next.extend_from_slice(&row.s_next);
            b.done.push(row.done as u8 as f32);
            b.violation.push(row.violation as u8 as f32);
        }
        b
    }
    /// All stored states (for the world model's normaliser).
    pub fn states(&self) -> impl Iterator<Item = &[f32]> {
        self.rows.iter().map(|r| &r.s[..])
    }
}

/// A ring of states, row-major.
pub struct StateRing {
    data: Vec<f32>,
    capacity: usize,
    written: usize,
}

impl StateRing {
    pub fn new(capacity: usize) -> Self {
        StateRing { data: Vec::new(), capacity: capacity.max(1), written: 0 }
    }
    pub fn len(&self) -> usize {
        self.data.len() / OBS_DIM
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    pub fn push(&mut self, s: &[f32]) {
        debug_assert_eq!(s.len(), OBS_DIM);
        if self.len() < self.capacity {
            self.data.extend_from_slice(s);
        } else {
            let i = self.written % self.capacity;
            self.data[i * OBS_DIM..(i + 1) * OBS_DIM].copy_from_slice(s);
        }
        self.written += 1;
    }
    /// `n` states drawn uniformly with replacement, flat.
    pub fn sample(&self, n: usize, rng: &mut Rng) -> Vec<f32> {
        let len = self.len();
        if len == 0 {
            return Vec::new();
        }
        (0..n)
            .flat_map(|_| {
                let i = rng.below(len);
                self.data[i * OBS_DIM..(i + 1) * OBS_DIM].iter().copied()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(r: f32) -> Step {
        Step { s: [r; OBS_DIM], a: [0.0; 2], r, c: 0.0, s_next: [0.0; OBS_DIM], done: false, violation: r < 0.0 }
    }

    #[test]
    fn the_ring_keeps_the_newest_and_the_reward_range_all() {
        let mut b = Replay::new(2);
        for r in [-30.0, 1.0, 2.0] {
            b.push(step(r));
        }
        assert_eq!(b.len(), 2);
        // -30 was overwritten but still bounds the range (SMBPO's r_min is over all data seen).
        assert_eq!(b.reward_range, Some((-30.0, 2.0)));
        let batch = b.sample(50, &mut Rng::new(1));
        assert!(batch.r.iter().all(|r| *r == 1.0 || *r == 2.0) && batch.violation.iter().all(|v| *v == 0.0));
        assert_eq!(batch.s.len(), 50 * OBS_DIM);
        // The running range leaves out the steps that end the episode: a +20 success and a
        // -30 crash widen the full range only.
        let mut b = Replay::new(8);
        for (r, done) in [(0.5, false), (20.5, true), (-1.0, false), (-30.0, true)] {
            b.push(Step { done, ..step(r) });
        }
        assert_eq!(b.reward_range, Some((-30.0, 20.5)));
        assert_eq!(b.running_reward_range, Some((-1.0, 0.5)));
    }

    #[test]
    fn the_state_ring_overwrites_in_order() {
        let mut s = StateRing::new(2);
        for v in [1.0, 2.0, 3.0] {
            s.push(&[v; OBS_DIM]);
        }
        assert_eq!(s.len(), 2);
        let drawn = s.sample(20, &mut Rng::new(2));
        assert!(drawn.iter().all(|v| *v == 2.0 || *v == 3.0));
    }
}
