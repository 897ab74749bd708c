//! How much of the machine the runners use: the wall time real-time and `max` runs spend
//! computing their batches, summed over sessions. The HTTP layer samples it (`busy_seconds`
//! over a window) to refuse new runs when the runners can no longer keep real time.

use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::time::Duration;

static BUSY_NS: AtomicU64 = AtomicU64::new(0);

/// Count a batch's computing time.
pub(super) fn record(d: Duration) {
    BUSY_NS.fetch_add(d.as_nanos().min(u64::MAX as u128) as u64, Relaxed);
}

/// Runner computing time since the start, s (a counter: take differences).
pub fn busy_seconds() -> f64 {
    BUSY_NS.load(Relaxed) as f64 * 1e-9
}
