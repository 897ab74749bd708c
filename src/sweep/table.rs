//! A sweep's results as a table: Arrow record batches, Parquet and CSV bytes, merging shards.
//! Bytes in, bytes out: reading and writing files is the caller's business.
//!
//! Columns, in order: `run` (uint64), `seed` (uint64), one float64 column per axis named by its
//! path (an axis on `seed` is the `seed` column), `status` (string), the float64 metrics
//! [`METRICS`] (null where a metric does not apply), `equilibrium` (int32, null when none was
//! reached), `equilibrium_kind` (string) and `message` (string, why a run failed or stopped).
//! Parquet files carry the key-value metadata `gimbald.sweep.spec_sha256`,
//! `gimbald.sweep.shard` (`I/N`) and `gimbald.sweep.runs`.

use std::sync::Arc;

use arrow_array::{
    Array, ArrayRef, Float64Array, Int32Array, RecordBatch, StringArray, UInt64Array,
};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use super::exec::{Plan, RunRecord};
use super::metrics::Metrics;
use crate::analysis::EquilibriumKind;

/// A metric column: its name and how to read it off a run's figures.
pub type MetricColumn = (&'static str, fn(&Metrics) -> Option<f64>);

/// The metric columns, in table order.
pub const METRICS: &[MetricColumn] = &[
    ("final_t", |m| Some(m.final_t)),
    ("final_theta", |m| Some(m.final_state[0])),
    ("final_phi", |m| Some(m.final_state[1])),
    ("final_theta_dot", |m| Some(m.final_state[2])),
    ("final_phi_dot", |m| Some(m.final_state[3])),
    ("final_error", |m| m.final_error),
    ("settling_time", |m| m.settling_time),
    ("overshoot_theta", |m| m.overshoot[0]),
    ("overshoot_phi", |m| m.overshoot[1]),
    ("rise_time_theta", |m| m.rise_time[0]),
    ("rise_time_phi", |m| m.rise_time[1]),
    ("peak_torque_theta", |m| Some(m.peak_torque[0])),
    ("peak_torque_phi", |m| Some(m.peak_torque[1])),
    ("saturated_time_theta", |m| m.saturated_time[0]),
    ("saturated_time_phi", |m| m.saturated_time[1]),
    ("control_energy", |m| Some(m.control_energy)),
];

/// Metadata keys.
pub const KEY_SPEC: &str = "gimbald.sweep.spec_sha256";
/// The shard a file holds, `I/N`.
pub const KEY_SHARD: &str = "gimbald.sweep.shard";
/// The sweep's total runs.
pub const KEY_RUNS: &str = "gimbald.sweep.runs";

/// The name of an equilibrium kind in tables.
pub fn kind_name(k: EquilibriumKind) -> &'static str {
    match k {
        EquilibriumKind::Stable => "stable",
        EquilibriumKind::Saddle => "saddle",
        EquilibriumKind::Unstable => "unstable",
        EquilibriumKind::Degenerate => "degenerate",
    }
}

/// The axis columns of a plan (an axis on `seed` is the `seed` column itself).
fn axis_columns(plan: &Plan) -> impl Iterator<Item = (usize, &String)> {
    plan.axis_names
        .iter()
        .enumerate()
        .filter(|(_, n)| n.as_str() != "seed")
}

/// The table's schema.
pub fn schema(plan: &Plan) -> SchemaRef {
    let mut fields = vec![
        Field::new("run", DataType::UInt64, false),
        Field::new("seed", DataType::UInt64, false),
    ];
    for (_, name) in axis_columns(plan) {
        fields.push(Field::new(name, DataType::Float64, false));
    }
    fields.push(Field::new("status", DataType::Utf8, false));
    for (name, _) in METRICS {
        fields.push(Field::new(*name, DataType::Float64, true));
    }
    fields.push(Field::new("equilibrium", DataType::Int32, true));
    fields.push(Field::new("equilibrium_kind", DataType::Utf8, true));
    fields.push(Field::new("message", DataType::Utf8, true));
    Arc::new(Schema::new(fields))
}

/// The rows as one record batch.
pub fn batch(plan: &Plan, rows: &[RunRecord]) -> Result<RecordBatch, String> {
    let mut cols: Vec<ArrayRef> = vec![
        Arc::new(UInt64Array::from_iter_values(rows.iter().map(|r| r.run))),
        Arc::new(UInt64Array::from_iter_values(rows.iter().map(|r| r.seed))),
    ];
    for (k, _) in axis_columns(plan) {
        cols.push(Arc::new(Float64Array::from_iter_values(
            rows.iter().map(|r| r.axes[k]),
        )));
    }
    cols.push(Arc::new(StringArray::from_iter_values(
        rows.iter().map(|r| r.status.name()),
    )));
    for (_, get) in METRICS {
        cols.push(Arc::new(Float64Array::from_iter(
            rows.iter().map(|r| get(&r.metrics)),
        )));
    }
    cols.push(Arc::new(Int32Array::from_iter(
        rows.iter().map(|r| r.equilibrium.map(|e| e.index)),
    )));
    cols.push(Arc::new(StringArray::from_iter(
        rows.iter()
            .map(|r| r.equilibrium.map(|e| kind_name(e.kind))),
    )));
    cols.push(Arc::new(StringArray::from_iter(
        rows.iter().map(|r| r.message.as_deref()),
    )));
    RecordBatch::try_new(schema(plan), cols).map_err(|e| e.to_string())
}

/// Which shard of which sweep a table holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ShardInfo {
    /// The sweep's spec hash.
    pub spec_sha256: String,
    /// Shard index.
    pub index: u64,
    /// Shard count.
    pub count: u64,
    /// The sweep's total runs.
    pub runs: u64,
}

impl ShardInfo {
    /// The runs of this shard (the partition of [`Plan::shard`]).
    pub fn range(&self) -> std::ops::Range<u64> {
        super::exec::shard_range(self.runs, self.index, self.count)
    }
}

/// Parquet bytes of `batches` (all of `schema`) as shard `info`.
pub fn parquet_bytes(
    schema: SchemaRef,
    batches: &[RecordBatch],
    info: &ShardInfo,
) -> Result<Vec<u8>, String> {
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_key_value_metadata(Some(vec![
            KeyValue::new(KEY_SPEC.to_string(), info.spec_sha256.clone()),
            KeyValue::new(
                KEY_SHARD.to_string(),
                format!("{}/{}", info.index, info.count),
            ),
            KeyValue::new(KEY_RUNS.to_string(), info.runs.to_string()),
        ]))
        .set_created_by(format!("gimbald {}", env!("CARGO_PKG_VERSION")))
        .build();
    let mut out = Vec::new();
    let mut w = ArrowWriter::try_new(&mut out, schema, Some(props)).map_err(|e| e.to_string())?;
    for b in batches {
        w.write(b).map_err(|e| e.to_string())?;
    }
    w.close().map_err(|e| e.to_string())?;
    Ok(out)
}

/// Read a Parquet file's shard metadata and rows.
pub fn read_parquet(bytes: Vec<u8>) -> Result<(ShardInfo, Vec<RecordBatch>), String> {
    read_parts(bytes).map(|(info, _, batches)| (info, batches))
}

/// A Parquet file's shard metadata, its columns (without the file's metadata) and rows.
fn read_parts(bytes: Vec<u8>) -> Result<(ShardInfo, SchemaRef, Vec<RecordBatch>), String> {
    let b = ParquetRecordBatchReaderBuilder::try_new(bytes::Bytes::from(bytes))
        .map_err(|e| format!("not a Parquet file: {e}"))?;
    let kv = b
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .cloned()
        .unwrap_or_default();
    let get = |k: &str| {
        kv.iter()
            .find(|x| x.key == k)
            .and_then(|x| x.value.clone())
            .ok_or_else(|| format!("no `{k}` metadata: not a gimbald sweep file"))
    };
    let shard = get(KEY_SHARD)?;
    let (i, n) = shard
        .split_once('/')
        .and_then(|(i, n)| Some((i.parse().ok()?, n.parse().ok()?)))
        .filter(|&(i, n): &(u64, u64)| n > 0 && i < n)
        .ok_or_else(|| format!("bad `{KEY_SHARD}` metadata `{shard}`"))?;
    let info = ShardInfo {
        spec_sha256: get(KEY_SPEC)?,
        index: i,
        count: n,
        runs: get(KEY_RUNS)?
            .parse()
            .map_err(|_| format!("bad `{KEY_RUNS}` metadata"))?,
    };
    let schema = Arc::new(Schema::new(b.schema().fields().clone()));
    let reader = b.build().map_err(|e| e.to_string())?;
    let batches = reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| e.to_string())?;
    Ok((info, schema, batches))
}

/// The `run` column's values.
fn runs_of(batches: &[RecordBatch]) -> Result<Vec<u64>, String> {
    let mut out = Vec::new();
    for b in batches {
        let col = b
            .column_by_name("run")
            .and_then(|c| c.as_any().downcast_ref::<UInt64Array>())
            .ok_or("no uint64 `run` column")?;
        out.extend(col.values().iter().copied());
    }
    Ok(out)
}

/// Merge shard files (name, bytes) into the whole sweep's rows, in run order. Every shard of
/// one sweep must be there exactly once, each holding exactly its runs.
pub fn merge(
    parts: Vec<(String, Vec<u8>)>,
) -> Result<(ShardInfo, SchemaRef, Vec<RecordBatch>), String> {
    if parts.is_empty() {
        return Err("no part files to merge".into());
    }
    let mut read = Vec::new();
    for (name, bytes) in parts {
        let (info, schema, batches) = read_parts(bytes).map_err(|e| format!("{name}: {e}"))?;
        read.push((name, info, schema, batches));
    }
    let (first_name, first) = (read[0].0.clone(), read[0].1.clone());
    let mut seen: std::collections::BTreeMap<u64, String> = Default::default();
    for (name, info, _, _) in &read {
        if info.spec_sha256 != first.spec_sha256 || info.runs != first.runs {
            return Err(format!(
                "{name} is from another sweep than {first_name} (spec {} vs {})",
                &info.spec_sha256[..12.min(info.spec_sha256.len())],
                &first.spec_sha256[..12.min(first.spec_sha256.len())]
            ));
        }
        if info.count != first.count {
            return Err(format!(
                "{name} is shard {}/{} but {first_name} is shard {}/{}: one sweep, one shard count",
                info.index, info.count, first.index, first.count
            ));
        }
        if let Some(other) = seen.insert(info.index, name.clone()) {
            return Err(format!(
                "shard {} of {} appears twice: {other} and {name}",
                info.index, info.count
            ));
        }
    }
    if seen.len() as u64 != first.count {
        let missing: Vec<String> = (0..first.count)
            .filter(|i| !seen.contains_key(i))
            .take(10)
            .map(|i| i.to_string())
            .collect();
        let more = first.count - seen.len() as u64;
        return Err(format!(
            "{more} of {} shards missing: {}{} (part-I.parquet for I in 0..{})",
            first.count,
            missing.join(", "),
            if more > 10 { ", ..." } else { "" },
            first.count
        ));
    }
    read.sort_by_key(|(_, info, _, _)| info.index);
    let schema = read[0].2.clone();
    let mut all = Vec::new();
    for (name, info, cols, batches) in read {
        if cols.fields() != schema.fields() {
            return Err(format!("{name}: its columns differ from the other parts"));
        }
        let runs = runs_of(&batches).map_err(|e| format!("{name}: {e}"))?;
        let want = info.range();
        if runs.len() as u64 != want.end - want.start
            || runs.iter().zip(want.clone()).any(|(a, b)| *a != b)
        {
            return Err(format!(
                "{name}: shard {}/{} should hold runs {}..{} in order, it holds {} rows",
                info.index,
                info.count,
                want.start,
                want.end,
                runs.len()
            ));
        }
        all.extend(batches);
    }
    Ok((
        ShardInfo {
            index: 0,
            count: 1,
            ..first
        },
        schema,
        all,
    ))
}

/// CSV of the batches: a header row, then one row per run; floats in their shortest
/// round-trip form (`NaN`, `inf`, `-inf` for the non-finite), nulls empty, strings quoted when
/// they need it.
pub fn csv_bytes(schema: &Schema, batches: &[RecordBatch]) -> Vec<u8> {
    use std::fmt::Write;
    let mut s = String::new();
    let names: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
    s.push_str(&names.join(","));
    s.push('\n');
    for b in batches {
        for row in 0..b.num_rows() {
            for (k, col) in b.columns().iter().enumerate() {
                if k > 0 {
                    s.push(',');
                }
                if col.is_null(row) {
                    continue;
                }
                let any = col.as_any();
                if let Some(a) = any.downcast_ref::<Float64Array>() {
                    let x = a.value(row);
                    if x.is_nan() {
                        s.push_str("NaN");
                    } else if x.is_infinite() {
                        s.push_str(if x > 0.0 { "inf" } else { "-inf" });
                    } else {
                        let _ = write!(s, "{x:?}");
                    }
                } else if let Some(a) = any.downcast_ref::<UInt64Array>() {
                    let _ = write!(s, "{}", a.value(row));
                } else if let Some(a) = any.downcast_ref::<Int32Array>() {
                    let _ = write!(s, "{}", a.value(row));
                } else if let Some(a) = any.downcast_ref::<StringArray>() {
                    let v = a.value(row);
                    if v.contains([',', '"', '\n', '\r']) {
                        let _ = write!(s, "\"{}\"", v.replace('"', "\"\""));
                    } else {
                        s.push_str(v);
                    }
                }
            }
            s.push('\n');
        }
    }
    s.into_bytes()
}

/// Count, minimum, maximum and mean of one metric over the runs that have it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stat {
    /// Runs with a finite value.
    pub count: u64,
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

/// Per-metric statistics of `rows` (metrics no run has are left out).
pub fn statistics(rows: &[RunRecord]) -> Vec<(&'static str, Stat)> {
    METRICS
        .iter()
        .filter_map(|(name, get)| {
            let mut st = Stat {
                count: 0,
                min: f64::INFINITY,
                max: f64::NEG_INFINITY,
                mean: 0.0,
            };
            let mut sum = 0.0;
            for r in rows {
                if let Some(x) = get(&r.metrics).filter(|x| x.is_finite()) {
                    st.count += 1;
                    st.min = st.min.min(x);
                    st.max = st.max.max(x);
                    sum += x;
                }
            }
            (st.count > 0).then(|| {
                st.mean = sum / st.count as f64;
                (*name, st)
            })
        })
        .collect()
}
