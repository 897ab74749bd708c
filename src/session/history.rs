//! A bounded ring buffer of samples that counts what it evicts.

use std::collections::VecDeque;

use crate::sim::Sample;

/// The last `capacity` samples of a session, plus counts of all recorded and evicted ones.
#[derive(Debug, Clone)]
pub struct History {
    samples: VecDeque<Sample>,
    capacity: usize,
    recorded: u64,
}

impl History {
    /// An empty history keeping at most `capacity` (>= 1) samples.
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            samples: VecDeque::with_capacity(capacity.min(4096)),
            capacity,
            recorded: 0,
        }
    }

    /// Append one sample, evicting the oldest when full. The buffer grows by doubling but
    /// never past `capacity` samples, so a full history takes capacity x 136 bytes.
    pub fn push(&mut self, s: Sample) {
        let len = self.samples.len();
        if len == self.capacity {
            self.samples.pop_front();
        } else if len == self.samples.capacity() {
            self.samples
                .reserve_exact(len.max(16).min(self.capacity - len));
        }
        self.samples.push_back(s);
        self.recorded += 1;
    }

    /// Append the kept tail of a batch of `total` samples (only the last `kept.len()` survived).
    pub fn extend_from(&mut self, kept: VecDeque<Sample>, total: u64) {
        let dropped = total - kept.len() as u64;
        self.recorded += dropped;
        for s in kept {
            self.push(s);
        }
    }

    /// Samples ever recorded.
    pub fn recorded(&self) -> u64 {
        self.recorded
    }

    /// Samples no longer kept.
    pub fn evicted(&self) -> u64 {
        self.recorded - self.samples.len() as u64
    }

    /// Copy of the kept samples with t > `since`, oldest first (binary search: O(log n + k)).
    pub fn since(&self, since: f64) -> Vec<Sample> {
        let start = self.samples.partition_point(|s| s.t <= since);
        self.samples.range(start..).cloned().collect()
    }

    /// The absolute index (counting every sample ever recorded) of the first kept sample with
    /// t > `since` (all kept when `None`).
    pub fn first_since(&self, since: Option<f64>) -> u64 {
        let start = since.map_or(0, |s| self.samples.partition_point(|x| x.t <= s));
        self.evicted() + start as u64
    }

    /// Copy of up to `max` samples from absolute index `from` on; `None` when some of them
    /// were evicted meanwhile.
    pub fn chunk(&self, from: u64, max: usize) -> Option<Vec<Sample>> {
        let evicted = self.evicted();
        if from < evicted {
            return None;
        }
        let start = ((from - evicted) as usize).min(self.samples.len());
        let end = start.saturating_add(max).min(self.samples.len());
        Some(self.samples.range(start..end).cloned().collect())
    }

    /// Copy of the kept samples, oldest first.
    pub fn to_vec(&self) -> Vec<Sample> {
        self.samples.iter().cloned().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::State;

    fn s(t: f64) -> Sample {
        Sample {
            t,
            state: State::default(),
            torque: [0.0; 2],
            control: None,
        }
    }

    #[test]
    fn evicts_oldest_and_counts() {
        let mut h = History::new(3);
        for k in 0..5 {
            h.push(s(k as f64));
        }
        assert_eq!(
            h.to_vec().iter().map(|x| x.t).collect::<Vec<_>>(),
            vec![2.0, 3.0, 4.0]
        );
        assert_eq!((h.recorded(), h.evicted()), (5, 2));
        // A batch of 10 of which only the last 3 were kept.
        h.extend_from((7..10).map(|k| s(k as f64)).collect(), 10);
        assert_eq!(
            h.to_vec().iter().map(|x| x.t).collect::<Vec<_>>(),
            vec![7.0, 8.0, 9.0]
        );
        assert_eq!((h.recorded(), h.evicted()), (15, 12));
    }

    #[test]
    fn a_full_history_allocates_its_capacity_not_the_next_power_of_two() {
        // The documented memory budget: 136 bytes a sample.
        assert_eq!(std::mem::size_of::<Sample>(), 136);
        let mut h = History::new(150_000);
        for k in 0..150_000 {
            h.push(s(k as f64));
        }
        // Doubling alone would reach 262,144 slots.
        assert!(h.samples.capacity() < 151_000, "{}", h.samples.capacity());
    }

    #[test]
    fn chunks_are_addressed_by_absolute_index_and_gaps_are_seen() {
        let mut h = History::new(4);
        for k in 0..6 {
            h.push(s(k as f64));
        }
        // Kept: t = 2..5, absolute indices 2..6.
        assert_eq!(h.first_since(None), 2);
        assert_eq!(h.first_since(Some(3.0)), 4);
        let c = h.chunk(3, 2).unwrap();
        assert_eq!(c.iter().map(|x| x.t).collect::<Vec<_>>(), vec![3.0, 4.0]);
        assert_eq!(h.chunk(6, 10).unwrap().len(), 0);
        h.push(s(6.0));
        assert!(h.chunk(2, 1).is_none(), "index 2 was evicted by the push");
    }
}
