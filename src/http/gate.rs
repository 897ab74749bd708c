//! The admission gate for heavy work: long hand steps, geometry, analysis, large trajectory
//! downloads. A fixed number of slots (the CPU cores by default) runs heavy jobs; the rest wait
//! in one bounded queue. A freed slot goes to the waiting tenant that holds the fewest slots
//! (among equals the one served longest ago; its earliest request), so one tenant's burst cannot take every slot from the others.
//! A request that waits longer than the queueing deadline, or finds the queue full, is answered
//! 503 `overloaded` with `Retry-After`; a tenant over its concurrent-heavy-jobs quota (running
//! plus waiting) 429 `quota-exceeded`. Light reads and `/healthz` never pass through it.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::oneshot;

use super::wire::{ApiError, ProblemType};

/// The gate's sizes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateSettings {
    /// Heavy jobs running at once.
    pub slots: usize,
    /// Heavy requests waiting at once (one more is 503 at once).
    pub queue: usize,
    /// Longest wait for a slot before 503.
    pub wait: Duration,
}

impl Default for GateSettings {
    /// One slot per core, 64 waiting, 2 s.
    fn default() -> Self {
        Self {
            slots: std::thread::available_parallelism().map_or(2, |n| n.get()),
            queue: 64,
            wait: Duration::from_secs(2),
        }
    }
}

struct Waiter {
    id: u64,
    tenant: Arc<str>,
    tx: oneshot::Sender<()>,
    /// A new request (counted against the queue bound), not admitted work taking its turn
    /// again (a download between chunks, a sweep's next slice).
    bounded: bool,
    /// Batch work (a sweep's next slice): served only when no other request waits.
    background: bool,
}

#[derive(Default)]
struct Inner {
    free: usize,
    held: HashMap<Arc<str>, usize>,
    /// When each tenant was last handed a slot (a tick of `next_id`).
    served: HashMap<Arc<str>, u64>,
    waiting: VecDeque<Waiter>,
    next_id: u64,
}

impl Inner {
    fn held_by(&self, tenant: &str) -> usize {
        self.held.get(tenant).copied().unwrap_or(0)
    }

    fn take(&mut self, tenant: &Arc<str>) {
        self.free -= 1;
        self.next_id += 1;
        self.served.insert(tenant.clone(), self.next_id);
        *self.held.entry(tenant.clone()).or_insert(0) += 1;
    }

    fn give_back(&mut self, tenant: &str) {
        self.free += 1;
        if let Some(n) = self.held.get_mut(tenant) {
            *n -= 1;
            if *n == 0 {
                self.held.remove(tenant);
            }
        }
    }

    /// Hand free slots to waiters: requests before batch work, then each to the waiting tenant
    /// holding the fewest, among equals the one served longest ago, its earliest request first.
    fn dispatch(&mut self) {
        while self.free > 0 && !self.waiting.is_empty() {
            let pick = (0..self.waiting.len())
                .min_by_key(|&i| {
                    let w = &self.waiting[i];
                    let t = &w.tenant;
                    (
                        w.background,
                        self.held_by(t),
                        self.served.get(t).copied().unwrap_or(0),
                        i,
                    )
                })
                .expect("not empty");
            let w = self.waiting.remove(pick).expect("in range");
            self.take(&w.tenant);
            if w.tx.send(()).is_err() {
                // Its request is gone (and will not look for the slot): take it back.
                self.give_back(&w.tenant);
            }
        }
        metrics::gauge!("gimbald_heavy_queue_depth").set(self.waiting.len() as f64);
    }
}

/// The gate (one per server).
pub struct Gate {
    settings: GateSettings,
    inner: Mutex<Inner>,
}

impl std::fmt::Debug for Gate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gate")
            .field("settings", &self.settings)
            .finish_non_exhaustive()
    }
}

/// A held slot; dropping it frees the slot.
pub struct Permit {
    gate: Arc<Gate>,
    tenant: Arc<str>,
}

impl Drop for Permit {
    fn drop(&mut self) {
        let mut g = self.gate.lock();
        g.give_back(&self.tenant);
        g.dispatch();
    }
}

impl std::fmt::Debug for Permit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Permit")
            .field("tenant", &self.tenant)
            .finish()
    }
}

/// A place in the queue; leaving it (a timeout, a client gone) gives up the place, or the slot
/// if one was handed over meanwhile.
struct Place {
    gate: Arc<Gate>,
    id: u64,
    tenant: Arc<str>,
    done: bool,
}

impl Drop for Place {
    fn drop(&mut self) {
        if self.done {
            return;
        }
        let mut g = self.gate.lock();
        if let Some(i) = g.waiting.iter().position(|w| w.id == self.id) {
            g.waiting.remove(i);
            metrics::gauge!("gimbald_heavy_queue_depth").set(g.waiting.len() as f64);
        } else {
            // Handed a slot just as it left.
            g.give_back(&self.tenant);
            g.dispatch();
        }
    }
}

/// Count a refused request by reason (`gimbald_rejections_total`).
pub fn rejected(reason: &'static str) {
    metrics::counter!("gimbald_rejections_total", "reason" => reason).increment(1);
}

impl Gate {
    /// A gate of these sizes (at least one slot).
    pub fn new(settings: GateSettings) -> Arc<Self> {
        let settings = GateSettings {
            slots: settings.slots.max(1),
            ..settings
        };
        Arc::new(Self {
            settings,
            inner: Mutex::new(Inner {
                free: settings.slots,
                ..Inner::default()
            }),
        })
    }

    /// The sizes.
    pub fn settings(&self) -> GateSettings {
        self.settings
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Wait for a slot for `tenant`, who may hold at most `quota` slots and places together
    /// (`None`: no quota).
    pub async fn enter(
        self: &Arc<Self>,
        tenant: &str,
        quota: Option<usize>,
    ) -> Result<Permit, ApiError> {
        self.enter_within(tenant, quota, Some(self.settings.wait), false)
            .await
    }

    /// A slot again for work already admitted (a download between chunks): no quota, no
    /// deadline, no queue bound (it already had its place), the same fair turn.
    pub async fn reenter(self: &Arc<Self>, tenant: &str) -> Result<Permit, ApiError> {
        self.enter_within(tenant, None, None, false).await
    }

    /// A slot for batch work taking its next turn (a sweep's slice): like [`Gate::reenter`],
    /// but every other waiting request goes first.
    pub async fn reenter_background(self: &Arc<Self>, tenant: &str) -> Result<Permit, ApiError> {
        self.enter_within(tenant, None, None, true).await
    }

    async fn enter_within(
        self: &Arc<Self>,
        tenant: &str,
        quota: Option<usize>,
        wait: Option<Duration>,
        background: bool,
    ) -> Result<Permit, ApiError> {
        let started = Instant::now();
        let tenant: Arc<str> = Arc::from(tenant);
        let (place, rx) = {
            let mut g = self.lock();
            if let Some(q) = quota {
                let queued = g.waiting.iter().filter(|w| w.tenant == tenant).count();
                let mine = g.held_by(&tenant) + queued;
                if mine >= q {
                    rejected("heavy_jobs");
                    return Err(ApiError::new(
                        ProblemType::QuotaExceeded,
                        format!(
                            "concurrent heavy jobs: this tenant has {mine} of its {q} running or \
                             waiting; retry when one has finished"
                        ),
                    ));
                }
            }
            if g.free > 0 && g.waiting.is_empty() {
                g.take(&tenant);
                drop(g);
                metrics::histogram!("gimbald_heavy_wait_seconds").record(0.0);
                return Ok(Permit {
                    gate: self.clone(),
                    tenant,
                });
            }
            let bounded = g.waiting.iter().filter(|w| w.bounded).count();
            if wait.is_some() && bounded >= self.settings.queue {
                rejected("queue_full");
                return Err(overloaded(format!(
                    "{bounded} heavy requests are already waiting for {} slots",
                    self.settings.slots
                )));
            }
            let id = g.next_id;
            g.next_id += 1;
            let (tx, rx) = oneshot::channel();
            g.waiting.push_back(Waiter {
                id,
                tenant: tenant.clone(),
                tx,
                bounded: wait.is_some(),
                background,
            });
            g.dispatch();
            let place = Place {
                gate: self.clone(),
                id,
                tenant: tenant.clone(),
                done: false,
            };
            (place, rx)
        };
        let mut place = place;
        let got = match wait {
            Some(w) => tokio::time::timeout(w, rx).await,
            None => Ok(rx.await),
        };
        match got {
            Ok(Ok(())) => {
                place.done = true;
                metrics::histogram!("gimbald_heavy_wait_seconds")
                    .record(started.elapsed().as_secs_f64());
                Ok(Permit {
                    gate: self.clone(),
                    tenant,
                })
            }
            // The sender is only dropped after a send or with the gate: treat as a timeout.
            Ok(Err(_)) | Err(_) => {
                drop(place);
                rejected("queue_deadline");
                Err(overloaded(format!(
                    "no slot for heavy work within {:.1} s ({} slots, all busy)",
                    self.settings.wait.as_secs_f64(),
                    self.settings.slots
                )))
            }
        }
    }

    /// Heavy jobs running and waiting now.
    pub fn load(&self) -> (usize, usize) {
        let g = self.lock();
        (self.settings.slots - g.free, g.waiting.len())
    }
}

fn overloaded(detail: String) -> ApiError {
    ApiError::new(ProblemType::Overloaded, detail)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gate(slots: usize, queue: usize, wait_ms: u64) -> Arc<Gate> {
        Gate::new(GateSettings {
            slots,
            queue,
            wait: Duration::from_millis(wait_ms),
        })
    }

    #[tokio::test]
    async fn a_freed_slot_goes_to_the_tenant_holding_fewest() {
        let g = gate(1, 10, 5_000);
        let first = g.enter("a", None).await.unwrap();
        // Tenant a queues three, then b two: they take turns, b first (never served yet).
        let order = Arc::new(Mutex::new(Vec::new()));
        let mut tasks = Vec::new();
        for (k, t) in ["a", "a", "a", "b", "b"].into_iter().enumerate() {
            let (g2, order) = (g.clone(), order.clone());
            tasks.push(tokio::spawn(async move {
                let p = g2.enter(t, None).await.unwrap();
                order.lock().unwrap().push(format!("{t}{k}"));
                tokio::time::sleep(Duration::from_millis(5)).await;
                drop(p);
            }));
            // Queue in this order.
            while g.load().1 < k + 1 {
                tokio::task::yield_now().await;
            }
        }
        drop(first);
        for t in tasks {
            t.await.unwrap();
        }
        // Both hold nothing once a's first permit is dropped; b was never served, so b3 goes
        // first, then the tenant served longest ago each time; each tenant's own keep order.
        assert_eq!(*order.lock().unwrap(), ["b3", "a0", "b4", "a1", "a2"]);
        assert_eq!(g.load(), (0, 0));
    }

    #[tokio::test]
    async fn batch_work_waits_behind_every_request_and_not_against_the_queue_bound() {
        let g = gate(1, 1, 5_000);
        let first = g.enter("a", None).await.unwrap();
        let order = Arc::new(Mutex::new(Vec::new()));
        let mut tasks = Vec::new();
        // Two sweep slices queue first (more than the queue bound of 1), then one request of
        // the tenant that holds the slot, which is still admitted and goes first.
        for (k, background) in [true, true, false].into_iter().enumerate() {
            let (g2, order) = (g.clone(), order.clone());
            tasks.push(tokio::spawn(async move {
                let p = if background {
                    g2.reenter_background("a").await.unwrap()
                } else {
                    g2.enter("a", None).await.unwrap()
                };
                order.lock().unwrap().push(k);
                tokio::time::sleep(Duration::from_millis(5)).await;
                drop(p);
            }));
            while g.load().1 < k + 1 {
                tokio::task::yield_now().await;
            }
        }
        drop(first);
        for t in tasks {
            t.await.unwrap();
        }
        assert_eq!(*order.lock().unwrap(), [2, 0, 1]);
    }

    #[tokio::test]
    async fn the_quota_counts_running_and_waiting_and_refusals_change_nothing() {
        let g = gate(1, 10, 5_000);
        let _p = g.enter("a", Some(2)).await.unwrap();
        let g2 = g.clone();
        let waiting = tokio::spawn(async move { g2.enter("a", Some(2)).await.map(|_| ()) });
        while g.load().1 < 1 {
            tokio::task::yield_now().await;
        }
        let e = g.enter("a", Some(2)).await.unwrap_err();
        assert_eq!(e.kind(), ProblemType::QuotaExceeded);
        assert_eq!(g.load(), (1, 1));
        waiting.abort();
        let _ = waiting.await;
        assert_eq!(g.load(), (1, 0), "an abandoned place is given up");
    }

    #[tokio::test]
    async fn a_full_queue_or_a_missed_deadline_is_overloaded() {
        let g = gate(1, 1, 50);
        let _p = g.enter("a", None).await.unwrap();
        let g2 = g.clone();
        let late = tokio::spawn(async move { g2.enter("b", None).await.map(|_| ()) });
        while g.load().1 < 1 {
            tokio::task::yield_now().await;
        }
        let full = g.enter("c", None).await.unwrap_err();
        assert_eq!(full.kind(), ProblemType::Overloaded);
        let timed_out = late.await.unwrap().unwrap_err();
        assert_eq!(timed_out.kind(), ProblemType::Overloaded);
        assert_eq!(g.load(), (1, 0));
    }
}
