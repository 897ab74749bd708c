//! `--foxglove N`: besides the native streams, N Foxglove clients (`/v1/foxglove`), each
//! subscribed to the `state` channel of every session of the run, in the same run.
//!
//! Foxglove messages carry simulated time, not the server's wall clock, so their delay is
//! measured per session against its fastest message: (receipt wall time - simulated time) minus
//! the smallest such value seen on that session (the sessions run at rate 1, so the difference
//! is constant for messages delivered at once). Counted: messages, the skips the server reports
//! in its `dropped` status messages, and early closes.

use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

use super::{BUCKET_US, NBUCKETS, after_key, bearer, number_prefix, unix_now};

/// What the Foxglove clients saw.
pub struct Stats {
    /// Counting (the measurement window).
    pub measuring: AtomicBool,
    /// Stop the clients.
    pub stop: AtomicBool,
    /// Messages received while measuring.
    pub messages: AtomicU64,
    /// Skips the server reported while measuring.
    pub dropped: AtomicU64,
    /// Connections that ended before the stop.
    pub closed_early: AtomicU64,
    /// Clients subscribed.
    pub subscribed: AtomicU64,
    hist: Mutex<Vec<u64>>,
}

impl Stats {
    /// Nothing seen yet.
    pub fn new() -> Self {
        Self {
            measuring: AtomicBool::new(false),
            stop: AtomicBool::new(false),
            messages: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            closed_early: AtomicU64::new(0),
            subscribed: AtomicU64::new(0),
            hist: Mutex::new(vec![0; NBUCKETS + 1]),
        }
    }

    /// The q-quantile of the delays, ms.
    pub fn quantile_ms(&self, q: f64) -> Option<f64> {
        let h = self.hist.lock().ok()?;
        let n: u64 = h.iter().sum();
        if n == 0 {
            return None;
        }
        let want = ((q * n as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, c) in h.iter().enumerate() {
            seen += c;
            if seen >= want {
                return Some(((i as u64 + 1) * BUCKET_US) as f64 / 1000.0);
            }
        }
        None
    }
}

/// One Foxglove client over `ws_base` subscribing to the state of `ids`.
pub async fn client(ws_base: String, ids: HashSet<String>, stats: Arc<Stats>) {
    let Ok(mut req) = format!("{ws_base}/v1/foxglove").into_client_request() else {
        return;
    };
    let h = req.headers_mut();
    h.insert(
        "sec-websocket-protocol",
        "foxglove.websocket.v1".parse().expect("a header value"),
    );
    if let Some(b) = bearer() {
        h.insert("authorization", b);
    }
    let Ok((mut ws, _)) = tokio_tungstenite::connect_async(req).await else {
        stats.closed_early.fetch_add(1, Relaxed);
        return;
    };
    let mut wanted = 0;
    let mut sub_of: HashMap<u32, usize> = HashMap::new();
    let mut next_sub = 0u32;
    let mut local = vec![0u64; NBUCKETS + 1];
    let mut best: Vec<f64> = Vec::new();
    let mut subscribed = false;
    while !stats.stop.load(Relaxed) {
        let m = tokio::select! {
            m = ws.next() => m,
            _ = tokio::time::sleep(std::time::Duration::from_millis(200)) => continue,
        };
        let Some(Ok(m)) = m else {
            stats.closed_early.fetch_add(1, Relaxed);
            break;
        };
        match m {
            Message::Text(t) => {
                let Ok(v) = serde_json::from_str::<Value>(t.as_str()) else {
                    continue;
                };
                match v["op"].as_str() {
                    Some("advertise") => {
                        let mut subs = Vec::new();
                        for c in v["channels"].as_array().into_iter().flatten() {
                            let topic = c["topic"].as_str().unwrap_or("");
                            let Some(id) = topic
                                .strip_prefix("/sessions/")
                                .and_then(|r| r.strip_suffix("/state"))
                            else {
                                continue;
                            };
                            if ids.contains(id) {
                                subs.push(json!({"id": next_sub, "channelId": c["id"]}));
                                sub_of.insert(next_sub, best.len());
                                best.push(f64::INFINITY);
                                next_sub += 1;
                                wanted += 1;
                            }
                        }
                        if !subs.is_empty() {
                            let m = json!({"op": "subscribe", "subscriptions": subs});
                            if ws.send(Message::text(m.to_string())).await.is_err() {
                                break;
                            }
                        }
                        if !subscribed && wanted == ids.len() {
                            subscribed = true;
                            stats.subscribed.fetch_add(1, Relaxed);
                        }
                    }
                    Some("status") if v["level"] == 1 => {
                        let n = v["message"]
                            .as_str()
                            .and_then(|s| s.split_whitespace().nth(1))
                            .and_then(|n| n.parse::<u64>().ok())
                            .unwrap_or(0);
                        if stats.measuring.load(Relaxed) {
                            stats.dropped.fetch_add(n, Relaxed);
                        }
                    }
                    _ => {}
                }
            }
            Message::Binary(b) if b.first() == Some(&1) && b.len() > 13 => {
                let now = unix_now();
                let sub = u32::from_le_bytes([b[1], b[2], b[3], b[4]]);
                let Some(&k) = sub_of.get(&sub) else { continue };
                let Ok(text) = std::str::from_utf8(&b[13..]) else {
                    continue;
                };
                let Some(t) =
                    after_key(text, "\"t\"").and_then(|s| number_prefix(s).parse::<f64>().ok())
                else {
                    continue;
                };
                let offset = now - t;
                if offset < best[k] {
                    best[k] = offset;
                }
                if stats.measuring.load(Relaxed) {
                    stats.messages.fetch_add(1, Relaxed);
                    let us = ((offset - best[k]) * 1e6).max(0.0) as u64;
                    local[((us / BUCKET_US) as usize).min(NBUCKETS)] += 1;
                }
            }
            _ => {}
        }
    }
    if let Ok(mut h) = stats.hist.lock() {
        for (a, b) in h.iter_mut().zip(local) {
            *a += b;
        }
    }
    let _ = ws.close(None).await;
}
