//! Parameter sweeps: many closed-loop runs of one base session with some parameters varied,
//! each reduced to a row of figures (README, "Sweeps").
//!
//! [`exec`] computes runs from a [`Plan`] (which builds any run from its index, so every
//! partition of the runs gives the same bits), [`metrics`] accumulates a run's figures sample by
//! sample without keeping its trajectory, and [`table`] turns rows into Arrow, Parquet and CSV
//! and merges shards. No I/O here: callers read and write the files.

pub mod exec;
pub mod metrics;
pub mod picture;
pub mod table;

pub use exec::{
    Outcome, Plan, Reached, RunRecord, RunSetup, Running, SetupError, Status, begin, resume,
    run_one, run_parallel, run_unless,
};
pub use metrics::{Accumulator, Metrics};
