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

    /// Append one sample, evicting the oldest when full.
    pub fn push(&mut self, s: Sample) {
        if self.samples.len() == self.capacity {
            self.samples.pop_front();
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
}
