//! Per-tenant quotas: sessions, history samples (the memory budget), running sessions, heavy
//! jobs at once (enforced by the [admission gate](super::gate)) and a request rate (a token bucket per tenant). They apply to non-admin tokens; admins (operators)
//! and servers with authentication off have none. Over a quota: 429 `quota-exceeded` with
//! `Retry-After`, saying which quota; nothing stored changes.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::auth::Principal;

/// The limits of one tenant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Quotas {
    /// Live sessions.
    pub sessions: usize,
    /// History samples over all its sessions (the sum of their `history_capacity`).
    pub history_samples: u64,
    /// Sessions running at once.
    pub running: usize,
    /// Heavy jobs (long steps, geometry, analysis, large downloads) running or waiting at once.
    pub heavy_jobs: usize,
    /// Sweeps queued or running at once.
    pub sweeps: usize,
    /// Output intervals of one sweep (runs x duration / dt).
    pub sweep_steps: u64,
    /// Requests per second (sustained).
    pub rate: f64,
    /// Requests in a burst above the rate.
    pub burst: f64,
}

impl Default for Quotas {
    fn default() -> Self {
        Self {
            sessions: 64,
            // 2,000,000 x 136 B = 272 MB of history at most per tenant.
            history_samples: 2_000_000,
            running: 16,
            heavy_jobs: 2,
            sweeps: 2,
            // About 10 core-minutes of closed-loop steps.
            sweep_steps: 2_000_000_000,
            rate: 200.0,
            burst: 400.0,
        }
    }
}

/// Quotas of every tenant, and their request buckets.
#[derive(Debug, Default)]
pub struct Limits {
    /// Applied to tenants without their own.
    pub default: Quotas,
    /// Per-tenant overrides.
    pub tenants: HashMap<String, Quotas>,
    buckets: Mutex<HashMap<String, (f64, Instant)>>,
}

impl Limits {
    /// Limits with these defaults and overrides.
    pub fn new(default: Quotas, tenants: HashMap<String, Quotas>) -> Self {
        Self {
            default,
            tenants,
            buckets: Mutex::new(HashMap::new()),
        }
    }

    /// The quotas of `who` (`None`: unlimited, for admins).
    pub fn of(&self, who: &Principal) -> Option<Quotas> {
        if who.admin {
            return None;
        }
        Some(*self.tenants.get(&*who.tenant).unwrap_or(&self.default))
    }

    /// Take one request from `who`'s bucket; `Err(seconds to wait)` when it is empty.
    pub fn admit(&self, who: &Principal) -> Result<(), f64> {
        let Some(q) = self.of(who) else {
            return Ok(());
        };
        let mut b = self.buckets.lock().unwrap_or_else(|e| e.into_inner());
        let now = Instant::now();
        // Looked up by `&str` first: the tenant's name is copied once, not per request.
        if !b.contains_key(&*who.tenant) {
            b.insert(who.tenant.to_string(), (q.burst.max(1.0), now));
        }
        let Some((tokens, at)) = b.get_mut(&*who.tenant) else {
            return Ok(());
        };
        *tokens = (*tokens + now.duration_since(*at).as_secs_f64() * q.rate).min(q.burst.max(1.0));
        *at = now;
        if *tokens >= 1.0 {
            *tokens -= 1.0;
            Ok(())
        } else {
            Err((1.0 - *tokens) / q.rate.max(1e-9))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bucket_admits_the_burst_then_the_rate() {
        let q = Quotas {
            rate: 10.0,
            burst: 5.0,
            ..Quotas::default()
        };
        let l = Limits::new(q, HashMap::new());
        let who = Principal {
            tenant: "a".into(),
            admin: false,
        };
        for _ in 0..5 {
            assert!(l.admit(&who).is_ok());
        }
        let wait = l.admit(&who).unwrap_err();
        assert!(wait > 0.0 && wait <= 0.1 + 1e-9, "{wait}");
        // Admins are not limited.
        let admin = Principal {
            tenant: "a".into(),
            admin: true,
        };
        assert!((0..100).all(|_| l.admit(&admin).is_ok()));
    }
}
