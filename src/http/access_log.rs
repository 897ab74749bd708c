//! The JSON log's event formatter: tracing-subscriber's JSON lines, with the access log's own line
//! (target `gimbald::access`, one per request) written directly into one buffer.
//!
//! The generic JSON formatter serializes every event through serde into a map, formats the time
//! through `fmt`, and costs a request about a tenth of its CPU; the access line has a fixed shape
//! (a message and a handful of string and integer fields), so it is written here in the same
//! JSON shape (`timestamp`, `level`, `fields`, `target`, keys in that order). Every other event,
//! and an access event inside a span, goes to the generic formatter.

use std::fmt;

use tracing::field::{Field, Visit};
use tracing::{Event, Subscriber};
use tracing_subscriber::fmt::format::{Format, Json, JsonFields, Writer};
use tracing_subscriber::fmt::{FmtContext, FormatEvent};
use tracing_subscriber::registry::LookupSpan;

/// The request id header, which every access line records: a client's own is kept, else the
/// edge layer (`super::EdgeLayer`) makes one.
pub const X_REQUEST_ID: axum::http::HeaderName =
    axum::http::HeaderName::from_static("x-request-id");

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
        let mut line = String::with_capacity(512);
        line.push_str("{\"timestamp\":\"");
        rfc3339_micros(&mut line, std::time::SystemTime::now());
        line.push_str("\",\"level\":\"");
        line.push_str(event.metadata().level().as_str());
        line.push_str("\",\"fields\":{");
        let mut fields = Fields {
            out: &mut line,
            first: true,
        };
        event.record(&mut fields);
        line.push_str("},\"target\":");
        json_str(&mut line, TARGET);
        line.push_str("}\n");
        writer.write_str(&line)
    }
}

/// Writes an event's fields as JSON members.
struct Fields<'a> {
    out: &'a mut String,
    first: bool,
}

impl Fields<'_> {
    fn key(&mut self, field: &Field) {
        if !self.first {
            self.out.push(',');
        }
        self.first = false;
        json_str(self.out, field.name());
        self.out.push(':');
    }
}

impl Visit for Fields<'_> {
    fn record_str(&mut self, field: &Field, value: &str) {
        self.key(field);
        json_str(self.out, value);
    }

    fn record_u64(&mut self, field: &Field, value: u64) {
        self.key(field);
        digits(self.out, value, 1);
    }

    fn record_i64(&mut self, field: &Field, value: i64) {
        self.key(field);
        if value < 0 {
            self.out.push('-');
        }
        digits(self.out, value.unsigned_abs(), 1);
    }

    fn record_bool(&mut self, field: &Field, value: bool) {
        self.key(field);
        self.out.push_str(if value { "true" } else { "false" });
    }

    fn record_debug(&mut self, field: &Field, value: &dyn fmt::Debug) {
        self.key(field);
        self.out.push('"');
        let _ = fmt::Write::write_fmt(&mut Escaping(self.out), format_args!("{value:?}"));
        self.out.push('"');
    }
}

/// `s` as a JSON string, escaped as serde_json escapes it (`"`, `\\`, and the control
/// characters below U+0020: the short escapes where JSON has them, `\u00XX` otherwise). Field
/// names, methods, routes and tenants need none: they are copied whole.
fn json_str(out: &mut String, s: &str) {
    out.push('"');
    escape_into(out, s);
    out.push('"');
}

/// The inside of [`json_str`]: `s` escaped, without the quotes.
fn escape_into(out: &mut String, s: &str) {
    // Without early exit, so the compiler can test many bytes at a time.
    let special = s.as_bytes().iter().fold(false, |any, &b| {
        any | (b < 0x20) | (b == b'"') | (b == b'\\')
    });
    if !special {
        out.push_str(s);
        return;
    }
    let mut start = 0;
    for (i, b) in s.bytes().enumerate() {
        let short = match b {
            b'"' => "\\\"",
            b'\\' => "\\\\",
            b'\n' => "\\n",
            b'\r' => "\\r",
            b'\t' => "\\t",
            0x08 => "\\b",
            0x0c => "\\f",
            0..=0x1f => "",
            _ => continue,
        };
        out.push_str(&s[start..i]);
        if short.is_empty() {
            const HEX: &[u8; 16] = b"0123456789abcdef";
            out.push_str("\\u00");
            out.push(char::from(HEX[usize::from(b >> 4)]));
            out.push(char::from(HEX[usize::from(b & 15)]));
        } else {
            out.push_str(short);
        }
        start = i + 1;
    }
    out.push_str(&s[start..]);
}

/// Writes what is formatted into it as the inside of a JSON string.
struct Escaping<'a>(&'a mut String);

impl fmt::Write for Escaping<'_> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        escape_into(self.0, s);
        Ok(())
    }
}

/// `v` in decimal, zero-padded to at least `width` digits.
fn digits(out: &mut String, mut v: u64, width: usize) {
    let mut buf = [0u8; 20];
    let mut n = 0;
    while v > 0 || n < width {
        buf[19 - n] = b'0' + (v % 10) as u8;
        v /= 10;
        n += 1;
    }
    for &d in &buf[20 - n..] {
        out.push(char::from(d));
    }
}

/// `t` as RFC 3339 UTC with microseconds (`2026-12-23T23:09:51.252760Z`), the generic
/// formatter's timestamp.
fn rfc3339_micros(out: &mut String, t: std::time::SystemTime) {
    let d = t.duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    let secs = d.as_secs();
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, dd) = civil_from_days(days as i64);
    digits(out, y.max(0) as u64, 4);
    out.push('-');
    digits(out, m.into(), 2);
    out.push('-');
    digits(out, dd.into(), 2);
    out.push('T');
    digits(out, rem / 3600, 2);
    out.push(':');
    digits(out, rem / 60 % 60, 2);
    out.push(':');
    digits(out, rem % 60, 2);
    out.push('.');
    digits(out, d.subsec_micros().into(), 6);
    out.push('Z');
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
    fn strings_are_escaped_as_serde_json_escapes_them() {
        let mut all: String = (0u8..0x80).map(char::from).collect();
        all.push_str("ü€😀 end");
        for s in [all.as_str(), "", "plain", "\\\"", "a\u{1f}b\u{7f}"] {
            let mut out = String::new();
            json_str(&mut out, s);
            assert_eq!(out, serde_json::to_string(s).unwrap());
        }
        let mut out = String::new();
        for (v, w, text) in [
            (0, 1, "0"),
            (7, 2, "07"),
            (123_456, 6, "123456"),
            (u64::MAX, 1, "18446744073709551615"),
        ] {
            out.clear();
            digits(&mut out, v, w);
            assert_eq!(out, text);
        }
    }

    #[test]
    fn dates_from_day_counts() {
        // Known dates: the epoch, a leap day, the turn of a century, and Unix time 2e9.
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
        assert_eq!(civil_from_days(10_957), (2000, 1, 1));
        let mut s = String::new();
        rfc3339_micros(
            &mut s,
            std::time::UNIX_EPOCH + std::time::Duration::from_micros(2_000_000_000_000_001),
        );
        assert_eq!(s, "2033-05-18T03:33:20.000001Z");
    }
}
