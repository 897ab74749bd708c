//! The JSON log's event formatter: tracing-subscriber's JSON lines, with the access log's own line
//! (target `gimbald::access`, one per request) written directly into one buffer.
//!
//! The generic JSON formatter serializes every event through serde into a map, formats the time
//! through `fmt`, and costs a request about a tenth of its CPU; the access line has a fixed shape
//! (a message and a handful of string and integer fields), so it is written here in the same
//! JSON shape (`timestamp`, `level`, `fields`, `target`, keys in that order). Every other event,
//! and an access event inside a span, goes to the generic formatter.

use std::fmt;
use std::io::Write as _;

use tracing::field::{Field, Visit};
use tracing::{Event, Subscriber};
use tracing_subscriber::fmt::format::{Format, Json, JsonFields, Writer};
use tracing_subscriber::fmt::{FmtContext, FormatEvent};
use tracing_subscriber::registry::LookupSpan;

/// The target of the access log's events.
pub const TARGET: &str = "gimbald::access";

/// The JSON event formatter (see the module doc).
pub struct JsonLines {
    inner: Format<Json>,
}

impl Default for JsonLines {
    fn default() -> Self {
        Self {
            inner: tracing_subscriber::fmt::format()
                .json()
                .with_current_span(true),
        }
    }
}

impl<S> FormatEvent<S, JsonFields> for JsonLines
where
    S: Subscriber + for<'a> LookupSpan<'a>,
{
    fn format_event(
        &self,
        ctx: &FmtContext<'_, S, JsonFields>,
        mut writer: Writer<'_>,
        event: &Event<'_>,
    ) -> fmt::Result {
        if event.metadata().target() != TARGET || ctx.lookup_current().is_some() {
            return self.inner.format_event(ctx, writer, event);
        }
        let mut line = Vec::with_capacity(256);
        line.extend_from_slice(b"{\"timestamp\":\"");
        rfc3339_micros(&mut line, std::time::SystemTime::now());
        line.extend_from_slice(b"\",\"level\":\"");
        line.extend_from_slice(event.metadata().level().as_str().as_bytes());
        line.extend_from_slice(b"\",\"fields\":{");
        let mut fields = Fields {
            out: &mut line,
            first: true,
        };
        event.record(&mut fields);
        line.extend_from_slice(b"},\"target\":");
        json_str(&mut line, TARGET);
        line.extend_from_slice(b"}\n");
        // Only whole UTF-8 strings and ASCII went in.
        writer.write_str(std::str::from_utf8(&line).map_err(|_| fmt::Error)?)
    }
}

/// Writes an event's fields as JSON members.
struct Fields<'a> {
    out: &'a mut Vec<u8>,
    first: bool,
}

impl Fields<'_> {
    fn key(&mut self, field: &Field) {
        if !self.first {
            self.out.push(b',');
        }
        self.first = false;
        json_str(self.out, field.name());
        self.out.push(b':');
    }
}

impl Visit for Fields<'_> {
    fn record_str(&mut self, field: &Field, value: &str) {
        self.key(field);
        json_str(self.out, value);
    }

    fn record_u64(&mut self, field: &Field, value: u64) {
        self.key(field);
        let _ = write!(self.out, "{value}");
    }

    fn record_i64(&mut self, field: &Field, value: i64) {
        self.key(field);
        let _ = write!(self.out, "{value}");
    }

    fn record_bool(&mut self, field: &Field, value: bool) {
        self.key(field);
        self.out
            .extend_from_slice(if value { b"true" } else { b"false" });
    }

    fn record_debug(&mut self, field: &Field, value: &dyn fmt::Debug) {
        self.key(field);
        json_str(self.out, &format!("{value:?}"));
    }
}

/// `s` as a JSON string (quoted and escaped by serde_json).
fn json_str(out: &mut Vec<u8>, s: &str) {
    let _ = serde_json::to_writer(&mut *out, s);
}

/// `t` as RFC 3339 UTC with microseconds (`2026-12-23T23:09:51.252760Z`), the generic
/// formatter's timestamp.
fn rfc3339_micros(out: &mut Vec<u8>, t: std::time::SystemTime) {
    let d = t.duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    let secs = d.as_secs();
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, dd) = civil_from_days(days as i64);
    let _ = write!(
        out,
        "{y:04}-{m:02}-{dd:02}T{:02}:{:02}:{:02}.{:06}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60,
        d.subsec_micros()
    );
}

/// The proleptic Gregorian date of a day count from 1970-01-01 (H. Hinnant's `civil_from_days`).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (if m <= 2 { y + 1 } else { y }, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    #[derive(Clone, Default)]
    struct Buf(Arc<Mutex<Vec<u8>>>);

    impl std::io::Write for Buf {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().write_all(b)?;
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn lines(fast: bool, emit: impl Fn()) -> Vec<serde_json::Value> {
        let buf = Buf::default();
        let w = buf.clone();
        let builder = tracing_subscriber::fmt()
            .json()
            .with_current_span(true)
            .with_writer(move || w.clone());
        if fast {
            tracing::subscriber::with_default(
                builder.event_format(JsonLines::default()).finish(),
                &emit,
            );
        } else {
            tracing::subscriber::with_default(builder.finish(), &emit);
        }
        let text = String::from_utf8(buf.0.lock().unwrap().clone()).unwrap();
        text.lines()
            .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
            .collect()
    }

    #[test]
    fn the_access_line_is_the_generic_formatters_line() {
        let emit = || {
            let (method, route) = ("GET", "/v1/sessions/{id}/state");
            tracing::info!(target: "gimbald::access", method, route, status = 200u16,
                latency_us = 17u64, request_id = "a \"quoted\"\n\u{7f}id ü", tenant = "lab",
                "request");
            tracing::info!(target: "gimbald::access", signed = -3i64, ok = true, "request");
            tracing::warn!(target: "gimbald::other", n = 1u64, "not an access line");
            let span = tracing::info_span!("in_span", k = 1u64);
            let _g = span.enter();
            tracing::info!(target: "gimbald::access", status = 404u16, "request");
        };
        let (fast, generic) = (lines(true, emit), lines(false, emit));
        assert_eq!(fast.len(), 4);
        assert_eq!(fast.len(), generic.len());
        for (a, b) in fast.iter().zip(&generic) {
            let strip = |v: &serde_json::Value| {
                let mut v = v.clone();
                let ts = v["timestamp"].as_str().unwrap().to_string();
                v.as_object_mut().unwrap().remove("timestamp");
                (v, ts)
            };
            let ((a, ta), (b, tb)) = (strip(a), strip(b));
            assert_eq!(a, b);
            // Same shape of timestamp: 2026-12-23T23:09:51.252760Z.
            assert_eq!(ta.len(), tb.len(), "{ta} {tb}");
            assert_eq!(&ta[..10], &tb[..10], "{ta} {tb}");
        }
    }

    #[test]
    fn dates_from_day_counts() {
        // Known dates: the epoch, a leap day, the turn of a century, and Unix time 2e9.
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
        assert_eq!(civil_from_days(10_957), (2000, 1, 1));
        let mut s = Vec::new();
        rfc3339_micros(
            &mut s,
            std::time::UNIX_EPOCH + std::time::Duration::from_micros(2_000_000_000_000_001),
        );
        assert_eq!(s, b"2033-05-18T03:33:20.000001Z");
    }
}
