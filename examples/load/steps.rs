//! The store's load modes:
//!
//! - `--mode steps`: N clients, one session each, sending `POST step {"steps": 1}` back to back
//!   for the measurement time: acknowledged steps per second and the latency of each (p50, p99,
//!   max). Run it against a server on the default store and one started with `--ephemeral` to
//!   see what durability adds.
//! - `--mode fill`: create N sessions and step each until its history ring buffer is full (the
//!   state a restore-time measurement starts from); they are kept.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use tokio::sync::Semaphore;
use tokio::task::JoinSet;

/// A PID session tracking a setpoint, RK4 at 1 kHz, with `history` samples kept.
fn session_body(history: usize) -> Value {
    json!({
        "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
        "integrator": {"method": "rk4", "dt": 0.001},
        "controller": {"type": "pid", "kp": [4, 4], "ki": [0.5, 0.5], "kd": [4, 4]},
        "reference": {"type": "setpoint", "theta": 1.0, "phi": 0.5},
        "history_capacity": history,
    })
}

async fn create(client: &reqwest::Client, base: &str, body: &Value) -> Result<String, String> {
    let r = client
        .post(format!("{base}/v1/sessions"))
        .json(body)
        .send()
        .await
        .map_err(|e| format!("create: {e}"))?;
    if !r.status().is_success() {
        return Err(format!(
            "create: {} {}",
            r.status(),
            r.text().await.unwrap_or_default()
        ));
    }
    let v: Value = r.json().await.map_err(|e| format!("create: {e}"))?;
    v["id"]
        .as_str()
        .map(str::to_string)
        .ok_or_else(|| "create: no id".to_string())
}

/// The `q` quantile of sorted latencies, ms.
fn quantile_ms(sorted_us: &[u32], q: f64) -> Option<f64> {
    if sorted_us.is_empty() {
        return None;
    }
    let k = ((q * sorted_us.len() as f64).ceil() as usize).clamp(1, sorted_us.len()) - 1;
    Some(f64::from(sorted_us[k]) / 1000.0)
}

/// `--mode steps`.
pub async fn steps(
    client: reqwest::Client,
    base: String,
    clients: usize,
    warmup: u64,
    duration: u64,
    keep: bool,
) -> Result<(), String> {
    let mut ids = Vec::with_capacity(clients);
    for _ in 0..clients {
        ids.push(create(&client, &base, &session_body(1000)).await?);
    }
    println!("{clients} sessions created; stepping for {warmup} s warm-up + {duration} s");
    let measuring = Arc::new(AtomicBool::new(false));
    let stop = Arc::new(AtomicBool::new(false));
    let mut tasks = JoinSet::new();
    for id in ids.clone() {
        let (client, base, measuring, stop) = (
            client.clone(),
            base.clone(),
            measuring.clone(),
            stop.clone(),
        );
        tasks.spawn(async move {
            let url = format!("{base}/v1/sessions/{id}/step");
            let body = json!({"steps": 1});
            let (mut lat_us, mut errors) = (Vec::<u32>::with_capacity(1 << 16), 0u64);
            while !stop.load(Relaxed) {
                let t0 = Instant::now();
                let ok = match client.post(&url).json(&body).send().await {
                    Ok(r) => r.status().is_success() && r.bytes().await.is_ok(),
                    Err(_) => false,
                };
                if measuring.load(Relaxed) && !stop.load(Relaxed) {
                    if ok {
                        lat_us.push(t0.elapsed().as_micros().min(u32::MAX as u128) as u32);
                    } else {
                        errors += 1;
                    }
                }
            }
            (lat_us, errors)
        });
    }
    tokio::time::sleep(Duration::from_secs(warmup)).await;
    measuring.store(true, Relaxed);
    let t0 = Instant::now();
    tokio::time::sleep(Duration::from_secs(duration)).await;
    stop.store(true, Relaxed);
    let elapsed = t0.elapsed().as_secs_f64();
    let (mut all, mut errors) = (Vec::new(), 0);
    while let Some(r) = tasks.join_next().await {
        let (l, e) = r.map_err(|e| e.to_string())?;
        all.extend(l);
        errors += e;
    }
    all.sort_unstable();
    let rate = all.len() as f64 / elapsed;
    let (p50, p99) = (quantile_ms(&all, 0.5), quantile_ms(&all, 0.99));
    let max = all.last().map(|&u| f64::from(u) / 1000.0);
    println!(
        "acknowledged steps: {} in {elapsed:.1} s = {rate:.0}/s; latency p50 {} ms, p99 {} ms, max {} ms; {errors} errors",
        all.len(),
        p50.map_or("-".into(), |v| format!("{v:.3}")),
        p99.map_or("-".into(), |v| format!("{v:.3}")),
        max.map_or("-".into(), |v| format!("{v:.3}")),
    );
    println!(
        "SUMMARY {}",
        json!({"mode": "steps", "clients": clients, "acked": all.len(), "seconds": elapsed,
               "acked_per_s": rate, "p50_ms": p50, "p99_ms": p99, "max_ms": max, "errors": errors})
    );
    if !keep {
        for id in ids {
            let _ = client
                .delete(format!("{base}/v1/sessions/{id}"))
                .send()
                .await;
        }
    }
    Ok(())
}

/// `--mode fill`.
pub async fn fill(
    client: reqwest::Client,
    base: String,
    sessions: usize,
    concurrency: usize,
) -> Result<(), String> {
    const HISTORY: usize = 10_000;
    let t0 = Instant::now();
    let sem = Arc::new(Semaphore::new(concurrency));
    let mut tasks = JoinSet::new();
    for _ in 0..sessions {
        let (client, base, sem) = (client.clone(), base.clone(), sem.clone());
        tasks.spawn(async move {
            let _permit = sem.acquire().await.map_err(|e| e.to_string())?;
            let id = create(&client, &base, &session_body(HISTORY)).await?;
            let r = client
                .post(format!("{base}/v1/sessions/{id}/step"))
                .json(&json!({"steps": HISTORY}))
                .send()
                .await
                .map_err(|e| format!("step: {e}"))?;
            if !r.status().is_success() {
                return Err(format!("step: {}", r.status()));
            }
            Ok::<_, String>(id)
        });
    }
    let mut made = 0;
    while let Some(r) = tasks.join_next().await {
        r.map_err(|e| e.to_string())??;
        made += 1;
    }
    let secs = t0.elapsed().as_secs_f64();
    println!("{made} sessions with full histories ({HISTORY} samples each) in {secs:.1} s");
    println!(
        "SUMMARY {}",
        json!({"mode": "fill", "sessions": made, "history": HISTORY, "seconds": secs})
    );
    Ok(())
}
