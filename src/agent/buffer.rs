//! The replay buffer of section 3.4: a ring of transitions {s, a, s', r, c, Fear, policy_flag,
//! y, episode, step} plus the per-step collision label (eq 16's p_col target), the terminal
//! flag and the braking bound of s' (eq 19's safe next action), with uniform sampling of
//! batches (all rows, or only long / short rows) and of episode segments for eq (17).

use crate::env::observation::OBS_DIM;
use crate::rng::Rng;

/// A braking bound value meaning "no bound" (the vertical action is at most 1 anyway).
pub const NO_BOUND: f32 = 1.0;

#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub s: [f32; OBS_DIM],
    pub a: [f32; 2],
    pub s_next: [f32; OBS_DIM],
    pub r: f32,
    pub c: f32,
    pub fear: f32,
    /// policy_flag: true = long-term.
    pub long: bool,
    /// y: eq (17)'s "the trajectory ended with a collision", set when the episode ends: on
    /// the rows within `AgentConfig::gate_crash_horizon` steps before a crash (every row of a
    /// crashed episode when that is 0).
    pub y: bool,
    /// eq (16)'s p_col target: a collision at this step or within the configured horizon
    /// after it (`AgentConfig::collision_horizon`).
    pub col: bool,
    /// s' is terminal (collision, off-road, success): no bootstrap. Timeouts are not.
    pub done: bool,
    pub episode: u32,
    pub step: u32,
    /// Eq (15)'s normalised bound at s' ([`NO_BOUND`] without risk neighbours).
    pub bound_next: f32,
}

/// A sampled batch, flattened row-major.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    pub len: usize,
    pub s: Vec<f32>,
    pub a: Vec<f32>,
    pub s_next: Vec<f32>,
    pub r: Vec<f32>,
    pub c: Vec<f32>,
    pub done: Vec<f32>,
    pub col: Vec<f32>,
    pub bound_next: Vec<f32>,
    /// The Fear the online step imagined at the row's state (its prior action's).
    pub fear: Vec<f32>,
}

impl Batch {
    fn push(&mut self, row: &Row) {
        self.len += 1;
        self.s.extend_from_slice(&row.s);
        self.a.extend_from_slice(&row.a);
        self.s_next.extend_from_slice(&row.s_next);
        self.r.push(row.r);
        self.c.push(row.c);
        self.done.push(row.done as u8 as f32);
        self.col.push(row.col as u8 as f32);
        self.bound_next.push(row.bound_next);
        self.fear.push(row.fear);
    }
}

/// Which rows a batch may hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Rows {
    All,
    Long,
    Short,
}

pub struct ReplayBuffer {
    rows: Vec<Row>,
    capacity: usize,
    /// Rows ever written; row g lives at g % capacity while g >= written - len.
    written: u64,
    /// Global index of each episode's first row.
    episode_starts: Vec<u64>,
    current_start: Option<u64>,
    long_count: usize,
}

impl ReplayBuffer {
    pub fn new(capacity: usize) -> Self {
        ReplayBuffer {
            rows: Vec::new(),
            capacity: capacity.max(1),
            written: 0,
            episode_starts: Vec::new(),
            current_start: None,
            long_count: 0,
        }
    }
    pub fn len(&self) -> usize {
        self.rows.len()
    }
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }
    pub fn long_rows(&self) -> usize {
        self.long_count
    }
    fn oldest(&self) -> u64 {
        self.written - self.rows.len() as u64
    }

    pub fn push(&mut self, row: Row) {
        if self.current_start.is_none() || row.step == 0 {
            self.current_start = Some(self.written);
            self.episode_starts.push(self.written);
        }
        self.long_count += row.long as usize;
        if self.rows.len() < self.capacity {
            self.rows.push(row);
        } else {
            let i = (self.written % self.capacity as u64) as usize;
            self.long_count -= self.rows[i].long as usize;
            self.rows[i] = row;
        }
        self.written += 1;
        let oldest = self.oldest();
        self.episode_starts.retain(|g| *g >= oldest);
    }

    /// Ends the current episode. `collided` sets y on its last `y_horizon` rows (all of them
    /// for 0), and the collision label `col` on its last `horizon` rows (a collision within
    /// `horizon` steps).
    pub fn end_episode(&mut self, collided: bool, horizon: usize, y_horizon: usize) {
        if let Some(start) = self.current_start.take() {
            if collided {
                let first = start.max(self.oldest());
                for g in first..self.written {
                    let i = (g % self.capacity as u64) as usize;
                    if y_horizon == 0 || g + y_horizon as u64 >= self.written {
                        self.rows[i].y = true;
                    }
                    if g + horizon as u64 >= self.written {
                        self.rows[i].col = true;
                    }
                }
            }
        }
    }

    pub fn row(&self, global: u64) -> &Row {
        &self.rows[(global % self.capacity as u64) as usize]
    }

    /// Up to `n` rows drawn uniformly (with replacement) among those `which` allows.
    pub fn sample(&self, n: usize, which: Rows, rng: &mut Rng) -> Batch {
        let mut b = Batch::default();
        let available = match which {
            Rows::All => self.rows.len(),
            Rows::Long => self.long_count,
            Rows::Short => self.rows.len() - self.long_count,
        };
        if available == 0 {
            return b;
        }
        let mut attempts = 0;
        while b.len < n && attempts < 50 * n {
            attempts += 1;
            let row = &self.rows[rng.below(self.rows.len())];
            let ok = match which {
                Rows::All => true,
                Rows::Long => row.long,
                Rows::Short => !row.long,
            };
            if ok {
                b.push(row);
            }
        }
        b
    }

    /// A window of up to `max_len` rows at a uniformly drawn position of a random finished
    /// episode, with the Fear values of that episode's rows before the window (eq 17 replays
    /// the signals from 0.5 at the episode's start up to the window, then trains on the window:
    /// every part of an episode, the junction and the sudden vehicles included, reaches the
    /// gate's loss).
    pub fn episode_window(&self, max_len: usize, rng: &mut Rng) -> (Vec<f32>, Vec<&Row>) {
        // Only finished episodes: the running one's y is not known yet.
        let finished = self.episode_starts.len().saturating_sub(self.current_start.is_some() as usize);
        if finished == 0 || max_len == 0 {
            return (Vec::new(), Vec::new());
        }
        let k = rng.below(finished);
        let start = self.episode_starts[k];
        let end = self.episode_starts.get(k + 1).copied().unwrap_or(self.written);
        let at = start + rng.below((end - start) as usize) as u64;
        let prefix = (start..at).map(|g| self.row(g).fear).collect();
        let window = (at..end.min(at + max_len as u64)).map(|g| self.row(g)).collect();
        (prefix, window)
    }

    /// All stored states (for the normaliser).
    pub fn states(&self) -> impl Iterator<Item = &[f32]> {
        self.rows.iter().map(|r| &r.s[..])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(episode: u32, step: u32, long: bool) -> Row {
        Row {
            s: [step as f32; OBS_DIM],
            a: [0.0; 2],
            s_next: [0.0; OBS_DIM],
            r: 1.0,
            c: 0.0,
            fear: 0.1,
            long,
            y: false,
            col: false,
            done: false,
            episode,
            step,
            bound_next: NO_BOUND,
        }
    }

    #[test]
    fn y_marks_every_row_of_a_crashed_episode() {
        let mut b = ReplayBuffer::new(100);
        for t in 0..3 {
            b.push(row(0, t, true));
        }
        b.end_episode(false, 2, 0);
        for t in 0..4 {
            b.push(row(1, t, false));
        }
        b.end_episode(true, 2, 0);
        assert!((0..3).all(|g| !b.row(g).y));
        assert!((3..7).all(|g| b.row(g).y));
        // The last two rows of the crashed episode carry the collision label.
        assert_eq!((0..7).map(|g| b.row(g).col).collect::<Vec<_>>(), [false, false, false, false, false, true, true]);
        assert_eq!(b.long_rows(), 3);
    }

    #[test]
    fn a_crash_horizon_marks_only_the_rows_before_the_crash() {
        // A crashed episode of 5 rows (global 0-4) with y_horizon 2 and p_col's horizon 3:
        // y on rows 3, 4 (the last two), col on rows 2, 3, 4.
        let mut b = ReplayBuffer::new(100);
        for t in 0..5 {
            b.push(row(0, t, true));
        }
        b.end_episode(true, 3, 2);
        let y: Vec<bool> = (0..5).map(|g| b.row(g).y).collect();
        let col: Vec<bool> = (0..5).map(|g| b.row(g).col).collect();
        assert_eq!(y, [false, false, false, true, true]);
        assert_eq!(col, [false, false, true, true, true]);
    }

    #[test]
    fn windows_reach_every_part_of_long_episodes() {
        // One 200-step episode: windows of 32 rows start all over it, not only at step 0.
        let mut b = ReplayBuffer::new(1000);
        for t in 0..200 {
            b.push(row(0, t, true));
        }
        let mut rng = Rng::new(3);
        // The running episode is not drawn (its y is not known yet).
        assert!(b.episode_window(32, &mut rng).1.is_empty());
        b.end_episode(false, 1, 0);
        let starts: Vec<u32> = (0..200).map(|_| b.episode_window(32, &mut rng).1[0].step).collect();
        assert!(starts.iter().any(|s| *s > 150), "{:?}", starts.iter().max());
        assert!(starts.iter().any(|s| *s < 50));
    }

    #[test]
    fn the_ring_overwrites_the_oldest_and_segments_stay_inside_episodes() {
        let mut b = ReplayBuffer::new(5);
        for e in 0..3 {
            for t in 0..3 {
                b.push(row(e, t, t % 2 == 0));
            }
            b.end_episode(false, 1, 0);
        }
        assert_eq!(b.len(), 5);
        // Rows 4..9 remain: episode 1 steps 1-2 and episode 2 steps 0-2; only episode 2's
        // start is still stored.
        let mut rng = Rng::new(1);
        for _ in 0..20 {
            let (prefix, window) = b.episode_window(10, &mut rng);
            // Only episode 2 (rows of steps 0-2) can be drawn; the prefix holds the Fear of
            // the rows before the window, the window runs to the episode's end.
            let first = window[0].step as usize;
            assert_eq!(prefix.len(), first);
            assert_eq!(
                window.iter().map(|r| (r.episode, r.step)).collect::<Vec<_>>(),
                (first as u32..3).map(|t| (2, t)).collect::<Vec<_>>()
            );
        }
        let long = b.sample(8, Rows::Long, &mut rng);
        assert_eq!(long.len, 8);
        assert_eq!(b.long_rows(), 3);
    }
}
